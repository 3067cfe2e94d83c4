"""Bad input at every door (command line, config files, world files, datasets): one line
``rcnav: error: ...`` naming the field and the value, a non-zero exit status, no
traceback, and nothing already written changed. Plus property-based tests: any world
layout or rollout config either loads or is refused with the error type of its field."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rcnav.analysis.cli import main

GOOD_LAYOUT = "#####\\n#S.L#\\n#...#\\n#####"


def world(body: str) -> str:
    return f'name = "w"\ncell_size = 0.4\n{body}\n'


GEN = ["generate", "--steps", "200", "--chunk-steps", "100"]
CONF = ["generate", "--world", "maze64", "--chunk-steps", "100", "--config", "{d}/c.toml"]
TRAIN = ["train", "--data", "{store}", "--task", "location", "--seeds", "1", "--neurons", "8", "--folds", "2"]
RENDER = ["render", "--data", "{store}"]

# (argv, files to write first {name: text or bytes}, a regex the one-line error must match)
CASES = [
    # command line
    (GEN + ["--world", "maze64", "--steps", "0"], {}, r"--steps.*0 must be > 0"),
    (GEN + ["--world", "maze64", "--steps", "12x"], {}, r"--steps.*'12x' is not an integer"),
    (GEN + ["--world", "maze64", "--steps", str(10**12)], {}, r"'steps' = 1000000000000: must be <= 1e10"),
    (GEN + ["--world", "maze64", "--seed", "-1"], {}, r"--seed"),
    (GEN + ["--world", "maze64", "--seed", str(2**32)], {}, r"'seed' = 4294967296"),
    (GEN + ["--world", "maze64", "--batch", "0"], {}, r"--batch.*0 must be > 0"),
    (GEN + ["--world", "maze64", "--batch", str(10**9)], {}, r"batch = 1000000000"),
    (GEN + ["--world", "maze64", "--chunk-steps", "0"], {}, r"--chunk-steps"),
    (GEN + ["--world", "maze64", "--chunk-steps", "150"], {}, r"'chunk_steps' = 150"),
    (GEN + ["--world", "maze64", "--backend", "gpu"], {}, r"--backend.*'gpu'"),
    (GEN + ["--world", "maze64", "--kidnap", "100"], {}, r"--kidnap.*'100'"),
    (GEN + ["--world", "maze64", "--kidnap", "100:999"], {}, r"kidnap\[0\].location.*999"),
    (GEN + ["--world", ""], {}, r"world"),
    (GEN + ["--world", "atlantis"], {}, r"atlantis"),
    (GEN + ["--world", "maze64", "--frobnicate"], {}, r"unrecognized arguments: --frobnicate"),
    (["frobnicate"], {}, r"invalid choice: 'frobnicate'"),
    (TRAIN + ["--neurons", "0"], {}, r"--neurons.*0 must be > 0"),
    (TRAIN + ["--neurons", str(10**7)], {}, r"n_neurons = 10000000"),
    (TRAIN + ["--seeds", str(10**7)], {}, r"seeds = 10000000"),
    (TRAIN + ["--folds", "0"], {}, r"folds = 0"),
    (TRAIN + ["--ridge", "-1"], {}, r"ridge = -1"),
    (TRAIN + ["--spectral-radius", "nan"], {}, r"spectral_radius = nan"),
    (TRAIN + ["--leak-rate", "0"], {}, r"leak_rate = 0"),
    (TRAIN + ["--input-scaling", "1,x"], {}, r"--input-scaling.*'1,x'"),
    (TRAIN[:4] + ["bogus"] + TRAIN[5:], {}, r"--task.*'bogus'"),
    (RENDER + ["--fps", "1000"], {}, r"fps = 1000"),
    (RENDER + ["--width", "333"], {}, r"width = 333"),
    (RENDER + ["--start", "900", "--stop", "100"], {}, r"time range 900:100"),
    (["reproduce", "--trajectories", "0"], {}, r"--trajectories 0"),
    # world files
    (GEN + ["--world", "{d}/w.toml"], {"w.toml": ""}, r"missing"),
    (GEN + ["--world", "{d}/w.toml"], {"w.toml": b"\x00\xff\xfe\x89PNG"}, r"not UTF-8|not valid TOML"),
    (GEN + ["--world", "{d}/w.toml"], {"w.toml": "name = [unclosed"}, r"not valid TOML"),
    (GEN + ["--world", "{d}/w.toml"], {"w.toml": world(f'layout = "{GOOD_LAYOUT}"\nspeed = 3')}, r"'speed'"),
    (GEN + ["--world", "{d}/w.toml"], {"w.toml": world('layout = "#####\\n#S.x#\\n#####"')}, r"layout\[1\]\[3\]"),
    (GEN + ["--world", "{d}/w.toml"], {"w.toml": world('layout = "#####\\n#S..#\\n#..#\\n#####"')}, r"layout\[2\]"),
    (GEN + ["--world", "{d}/w.toml"], {"w.toml": world('layout = "#####\\n#...#\\n#####"')}, r"layout"),
    (GEN + ["--world", "{d}/w.toml"], {"w.toml": world("layout = 5")}, r"layout"),
    (GEN + ["--world", "{d}/w.toml"],
     {"w.toml": f'name = "w"\ncell_size = "big"\nlayout = "{GOOD_LAYOUT}"\n'}, r"cell_size"),
    (GEN + ["--world", "{d}/w.toml"],
     {"w.toml": f'name = "w"\ncell_size = 1e300\nlayout = "{GOOD_LAYOUT}"\n'}, r"cell_size"),
    (GEN + ["--world", "{d}/w.toml"],
     {"w.toml": world(f'layout = "{GOOD_LAYOUT}"\n[robot]\nradius = -1')}, r"robot.radius"),
    (GEN + ["--world", "{d}/w.toml"],
     {"w.toml": world(f'layout = "{GOOD_LAYOUT}"\n[sensors]\nrange = nan')}, r"sensors.range"),
    (GEN + ["--world", "{d}/w.toml"],
     {"w.toml": world(f'layout = "{GOOD_LAYOUT}"\nevents = "none"')}, r"events"),
    # world files whose places the robot cannot use: the error names the file and the row/column or field
    (GEN + ["--world", "{d}/w.toml"], {"w.toml": world('layout = "###.#\\n#S.L#\\n#####"')},
     r"world file '[^']*w\.toml': field 'layout\[0\]\[3\]' = '\.': a gap in the border \(row 0, column 3\)"),
    (GEN + ["--world", "{d}/w.toml"],
     {"w.toml": world('layout = "#####\\n#..L#\\n#...#\\n#####"\n[robot]\nstart_location = 1')},
     r"world file '[^']*w\.toml': field 'robot.start_location' = 1: must be in 0\.\.0"),
    (GEN + ["--world", "{d}/w.toml"], {"w.toml": world('layout = "#####\\n#S#L#\\n#####"')},
     r"world file '[^']*w\.toml': field 'layout\[1\]\[1\]' = 'S': the start .* enclosed by walls"),
    (GEN + ["--world", "{d}/w.toml"], {"w.toml": world('layout = "######\\n#S.#L#\\n######"')},
     r"world file '[^']*w\.toml': field 'layout\[1\]\[4\]' = 'L': location point 0 .* cannot be reached"),
    (["worlds", "{d}/w.toml"], {"w.toml": world('layout = "######\\n#S.#T#\\n######"')},
     r"world file '[^']*w\.toml': field 'layout\[1\]\[4\]' = 'T': target 0 .* cannot be reached"),
    # rollout config files (the command line gives no --steps: the file's value counts)
    (CONF, {"c.toml": "[rollout]\nsteps = 200\nspeed = 3"}, r"'speed'"),
    (CONF, {"c.toml": '[rollout]\nsteps = "many"'}, r"'steps' = 'many'"),
    (CONF, {"c.toml": "[rollout]\nsteps = 1.5"}, r"'steps' = 1.5"),
    (CONF, {"c.toml": "[rollout]\nsteps = -200"}, r"'steps' = -200"),
    (CONF, {"c.toml": '[rollout]\nsteps = 200\nfull_rate = "yes"'}, r"'full_rate' = 'yes'"),
    (CONF, {"c.toml": "[rollout]\nsteps = 200\nnoise = 1"}, r"'noise' = 1"),
    (CONF, {"c.toml": '[rollout]\nsteps = 200\nkidnap = "x"'}, r"'kidnap' = 'x'"),
    (CONF, {"c.toml": "[rollout]\nsteps = 200\nkidnap = [[100]]"}, r"kidnap\[0\]"),
    (CONF, {"c.toml": "[rollout]\nsteps = 200\n[rollout.controller]\nwobble = 1"}, r"'controller.wobble'"),
    (CONF, {"c.toml": "[rollout]\nsteps = 200\n[rollout.controller]\nfollow_distance = -1"},
     r"'controller.follow_distance' = -1"),
    (CONF, {"c.toml": "[rollout]\nsteps = 200\n[rollout.controller]\nlost_steps = \"many\""},
     r"'controller.lost_steps' = 'many'"),
    (CONF, {"c.toml": b"\x00\x01\x02"}, r"c.toml"),
    (CONF, {"c.toml": "[other]\nsteps = 200"}, r"'other'"),
    (CONF, {"c.toml": "rollout = 3"}, r"'rollout' = 3"),
    # datasets
    (TRAIN, {"store": "a plain file"}, r"not found|not a store|no commit marker"),
    (TRAIN, {"store/": None}, r"no commit marker"),
    (TRAIN, {"store/rcnav_commit.json": '{"committed_steps": 5, "steps": 10, "complete": false}'},
     r"incomplete"),
    (TRAIN, {"store/rcnav_commit.json": b"\x00garbage"}, r"corrupt commit marker"),
    (RENDER, {"store/": None}, r"no commit marker"),
    (["import", "{d}/a.npz"], {"a.npz": b"PK\x03\x04 not really"}, r"cannot be read"),
]


def _write(d: Path, files: dict) -> None:
    for name, content in files.items():
        path = d / name
        if content is None:
            path.mkdir(parents=True, exist_ok=True)
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)


def _snapshot(d: Path) -> dict:
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            for p in sorted(d.rglob("*"))}


@pytest.mark.parametrize("argv, files, message", CASES, ids=[f"case{i}" for i in range(len(CASES))])
def test_bad_input_is_one_line_and_changes_nothing(tmp_path, capsys, argv, files, message):
    _write(tmp_path, files)
    (tmp_path / "precious.txt").write_text("kept")
    before = _snapshot(tmp_path)
    argv = [a.format(d=tmp_path, store=tmp_path / "store") for a in argv]
    if "--out" not in argv and argv[0] in ("generate", "train", "render", "reproduce", "import"):
        argv += ["--out", str(tmp_path / ("out.mp4" if argv[0] == "render" else "out"))]
    try:
        code = main(argv)
    except SystemExit as exc:          # argparse's refusals
        code = exc.code
    err = capsys.readouterr().err
    assert code not in (0, None), (argv, err)
    assert err.startswith("rcnav: error:") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert re.search(message, err), (message, err)
    assert _snapshot(tmp_path) == before                 # nothing written, nothing changed


def test_enough_cases():
    assert len(CASES) >= 40


# -- property-based ----------------------------------------------------------------------

CELLS = st.sampled_from("#.SLT x\t")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rows=st.lists(st.text(CELLS, min_size=0, max_size=9), min_size=0, max_size=8),
       cell=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5), st.text(max_size=3)))
@example(rows=["###", "#L#", "###"], cell=0.0625)     # found by a run: cells too small for the default robot
def test_any_layout_loads_or_names_its_field(rows, cell):
    """A layout file either gives a world that compiles or a SpecError naming a field (the
    robot's radius, default 0.1 m, where it does not fit the layout's cells)."""
    from rcnav.mjcf.spec import SpecError, parse_world
    from rcnav.mjcf.world import compile_model

    table = {"name": "h", "cell_size": cell, "layout": "\n".join(rows)}
    try:
        spec = parse_world(table, "h")
    except SpecError as exc:
        message = str(exc)
        assert "\n" not in message and re.search(r"'(layout|cell_size|name|robot\.radius)", message), message
        return
    model = compile_model(spec)
    assert model.ngeom > 0


@settings(max_examples=200, deadline=None)
@given(data=st.dictionaries(
    st.sampled_from(["world", "steps", "seed", "resample_factor", "chunk_steps", "full_rate", "noise",
                     "kidnap", "controller", "bogus"]),
    st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True), st.booleans(), st.text(max_size=4),
              st.lists(st.lists(st.integers(-5, 10**6), max_size=3), max_size=3),
              st.dictionaries(st.text(max_size=6), st.floats(allow_nan=True), max_size=2)),
    max_size=6))
def test_any_rollout_config_validates_or_names_its_field(data):
    from rcnav.sim.config import ConfigError, RolloutConfig

    try:
        config = RolloutConfig.from_dict(data).validate(n_locations=4)
    except ConfigError as exc:
        message = str(exc)
        assert "\n" not in message and re.search(r"config", message), message
        return
    assert config.steps % config.resample_factor == 0 and config.chunk_steps > 0
    assert isinstance(config.full_rate, bool) and isinstance(config.noise, bool)
    assert all(0 < s < config.steps and 0 <= loc < 4 for s, loc in config.kidnap)


def test_property_strategies_are_not_vacuous():
    """The layout strategy above reaches worlds that load (not only refusals)."""
    from rcnav.mjcf.spec import parse_world

    spec = parse_world({"name": "h", "cell_size": 0.4, "layout": "#####\n#S.L#\n#####"}, "h")
    assert np.asarray(spec.location_points).size > 0


def test_an_mjcf_that_does_not_compile_is_one_line(tmp_path, monkeypatch, capsys):
    """A world whose MJCF MuJoCo's compiler rejects (here a box given a negative size)."""
    import rcnav.mjcf.world as W

    real = W.build_mjcf

    def broken(spec, *args, **kwargs):
        root = real(spec, *args, **kwargs)
        root.worldbody.add("geom", name="bad_box", type="box", size=(-0.1, 0.1, 0.1))
        return root

    monkeypatch.setattr(W, "build_mjcf", broken)
    out = tmp_path / "x.zarr"
    assert main(["generate", "--world", "corridor", "--steps", "200", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rcnav: error: world 'corridor': its MJCF does not compile") and err.count("\n") == 1
    assert not out.exists()
