"""World specs: the shipped worlds parse; malformed layouts and metadata get clear errors."""

import pytest

from rcnav import mjcf
from rcnav.mjcf.registry import PAPER_WORLDS
from rcnav.mjcf.spec import SpecError, parse_world

GOOD = """
#####
#S..#
#.L.#
#####
"""


def table(**over):
    data = {"name": "w", "cell_size": 0.5, "layout": GOOD}
    data.update(over)
    return data


def test_shipped_worlds_are_the_papers():
    assert mjcf.world_names()[:5] == list(PAPER_WORLDS)
    counts = {n: len(mjcf.load_world(n).location_points) for n in PAPER_WORLDS}
    assert counts == {"corridor": 0, "corridor_blink": 0, "maze64": 64, "symmetric29": 29,
                      "maze64_moving": 64}
    assert len(mjcf.load_world("corridor").events) == 4
    assert len(mjcf.load_world("maze64_moving").obstacles) == 11
    assert [o.kind for o in mjcf.load_world("corridor_blink").obstacles] == ["blink"]


def test_location_points_in_reading_order():
    spec = parse_world(table(), "w")
    assert spec.location_points == ((1.25, 0.75),)
    assert spec.start_point == (0.75, 1.25)


@pytest.mark.parametrize("over, field", [
    ({"layout": "#####\n#S..#\n#..#\n#####"}, "layout[2]"),
    ({"layout": "#####\n#S.x#\n#####"}, "layout[1][3]"),
    ({"layout": "#####\n#S...\n#####"}, "layout"),
    ({"layout": "#####\n#...#\n#####"}, "layout"),
    ({"layout": "#####\n#SS.#\n#####"}, "layout"),
    ({"layout": 5}, "layout"),
    ({"layout": ""}, "layout"),
    ({"cell_size": -1}, "cell_size"),
    ({"cell_size": "big"}, "cell_size"),
    ({"colour": 1}, "colour"),
    ({"robot": {"radius": 0}}, "robot.radius"),
    ({"robot": {"radius": 0.4}}, "robot"),
    ({"robot": {"wheels": 2}}, "robot.wheels"),
    ({"robot": {"speed": True}}, "robot.speed"),
    ({"sensors": {"noise_sigma": 2.0}}, "sensors.noise_sigma"),
    ({"sensors": {"range": float("nan")}}, "sensors.range"),
    ({"events": [{"id": 1, "p0": [0.5, 0.5], "p1": [0.5, 0.5], "direction": [1, 0], "duration": 2}]},
     "events[0].p1"),
    ({"events": [{"id": 2, "p0": [0.5, 0.5], "p1": [0.5, 1.0], "direction": [1, 0], "duration": 2}]},
     "events"),
    ({"events": [{"id": 1, "p0": [0.5, 0.5], "p1": [0.5, 1.0], "direction": [0, 0], "duration": 2}]},
     "events[0].direction"),
    ({"events": [{"id": 1, "p0": [0.5], "p1": [0.5, 1.0], "direction": [1, 0], "duration": 2}]},
     "events[0].p0"),
    ({"events": [{"id": 1, "p0": [0.5, 0.5], "p1": [0.5, 1.0], "direction": [1, 0], "duration": 0}]},
     "events[0].duration"),
    ({"obstacles": [{"kind": "spin", "p0": [1.0, 1.0], "half_size": [0.1, 0.1]}]}, "obstacles[0].kind"),
    ({"obstacles": [{"kind": "blink", "p0": [0.1, 0.1], "half_size": [0.1, 0.1],
                     "mean_interval_steps": 10.0}]}, "obstacles[0].p0"),
    ({"obstacles": [{"kind": "patrol", "p0": [1.0, 1.0], "half_size": [0.1, 0.1], "speed": 9.0}]},
     "obstacles[0].speed"),
    ({"robot": {"start_location": 3}}, "robot.start_location"),
])
def test_bad_specs_name_the_field(over, field):
    with pytest.raises(SpecError) as err:
        parse_world(table(**over), "w")
    message = str(err.value)
    assert f"'{field}" in message and "\n" not in message


def test_bad_files(tmp_path):
    with pytest.raises(SpecError, match="not found"):
        mjcf.load_world_file(tmp_path / "missing.toml")
    garbage = tmp_path / "garbage.toml"
    garbage.write_bytes(b"\x00\xff\xfe binary")
    with pytest.raises(SpecError, match="not UTF-8|not valid TOML"):
        mjcf.load_world_file(garbage)
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    with pytest.raises(SpecError, match="missing"):
        mjcf.load_world_file(empty)
    with pytest.raises(SpecError, match="unknown"):
        mjcf.load_world("no-such-world")
