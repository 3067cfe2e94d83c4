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


# Two 0.6 m rooms (cells of 0.2 m) joined by a one-cell (0.2 m) passage: the robot (0.2 m
# across) cannot pass it, so the location point in the right-hand room is unreachable.
NARROW = """
#########
#...#...#
#.S.#.L.#
#.......#
#########
"""
WIDE = NARROW.replace("#.S.#.L.#", "#.S...L.#")


@pytest.mark.parametrize("layout, extra, field, words", [
    ("###.#\n#S.L#\n#####", {}, "layout[0][3]", "row 0, column 3"),
    ("#####\n#S#L#\n#####", {}, "layout[1][1]", "enclosed by walls on all four sides"),
    ("######\n#S.#L#\n######", {}, "layout[1][4]", "location point 0 (row 1, column 4"),
    ("######\n#S.#T#\n######", {}, "layout[1][4]", "target 0 (row 1, column 4"),
    ("#####\n#..L#\n#...#\n#####", {"robot": {"start_location": 1}}, "robot.start_location", "must be in 0..0"),
    (NARROW, {"cell_size": 0.2}, "layout[2][6]", "narrower than the robot (0.20 m)"),
])
def test_world_file_errors_name_the_file_and_the_place(tmp_path, layout, extra, field, words):
    path = tmp_path / "sub" / "mine.toml"
    path.parent.mkdir()
    robot = "".join(f"{k} = {v}\n" for k, v in extra.get("robot", {}).items())
    path.write_text(f'name = "w"\ncell_size = {extra.get("cell_size", 0.5)}\nlayout = """\n{layout.strip()}\n"""\n'
                    + (f"[robot]\n{robot}" if robot else ""))
    with pytest.raises(SpecError) as err:
        mjcf.load_world_file(path)
    message = str(err.value)
    assert message.startswith(f"world file {str(path)!r}: field '{field}'"), message
    assert words in message and "\n" not in message


def test_reachability_counts_the_robot_radius():
    from rcnav.mjcf.reach import reach

    wide = parse_world(table(layout=WIDE, cell_size=0.2), "w")
    floor = reach(wide)
    assert floor.enters(2, 6) and floor.fits(*wide.start_point)
    assert not floor.fits(0.25, 0.5)                 # 0.05 m from the left wall: the body would touch it
    # one-cell (0.2 m) passages: open to a robot 0.18 m across, closed to one that fills them exactly
    corridor = "#######\n#S...L#\n#######"
    assert parse_world(table(layout=corridor, cell_size=0.2, robot={"radius": 0.09}), "w").location_points
    with pytest.raises(SpecError, match="touches a wall"):
        parse_world(table(layout=corridor, cell_size=0.2, robot={"radius": 0.1}), "w")


@pytest.mark.parametrize("rows", range(7, 13))
def test_reachability_does_not_depend_on_the_world_size(rows):
    """Targets beside walls, reached through their capture radius, in rooms of any height (cell
    centres are sub-cell centres: no rounding decides). Target 0 lies in the open, half a cell
    from the top wall; target 1 in a pocket one cell (the robot's width) wide, which the robot
    cannot enter: its centre comes no nearer than about one cell."""
    layout = "\n".join(["#########", "#.T..#T##", "#.......#", "#.......#", "#...S...#"]
                        + ["#.......#"] * (rows - 6) + ["#########"])
    spec = parse_world(table(layout=layout, cell_size=0.2), "w")        # capture radius 0.25 m
    assert len(spec.target_points) == 2
    with pytest.raises(SpecError, match=r"'layout\[1\]\[6\]' = 'T': target 1 "):
        parse_world(table(layout=layout, cell_size=0.2, targets={"capture_radius": 0.05}), "w")


def test_check_reports_a_store_world_with_unreachable_points():
    import dataclasses
    import json

    from rcnav.sim.check import _world_problems

    good = parse_world(table(layout=WIDE, cell_size=0.2), "w")
    assert _world_problems(json.loads(json.dumps(dataclasses.asdict(good)))) == []
    walled = dataclasses.replace(good, layout=tuple(NARROW.strip().splitlines()))    # as an old store may hold
    problems = _world_problems(json.loads(json.dumps(dataclasses.asdict(walled))))
    assert len(problems) == 1 and "'layout[2][6]'" in problems[0] and "cannot be reached" in problems[0]


def test_the_readme_layout_example_loads(tmp_path):
    from pathlib import Path

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    block = readme.split("### Layout format", 1)[1].split("```toml\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "my_world.toml"
    path.write_text("\n".join(line for line in block.splitlines() if not line.startswith("[")))  # tables as comments
    spec = mjcf.load_world_file(path)
    assert len(spec.location_points) == 2 and len(spec.target_points) == 1
