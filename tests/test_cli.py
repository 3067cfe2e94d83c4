"""The CLI: worlds, show-world, export-world, generate; bad input gets one line and exit 2."""

import subprocess
import sys
from pathlib import Path

import pytest

from rcnav.analysis.cli import main


def test_worlds_lists_the_five(capsys):
    assert main(["worlds"]) == 0
    out = capsys.readouterr().out
    for name in ("corridor", "corridor_blink", "maze64", "symmetric29", "maze64_moving"):
        assert name in out


def test_worlds_summarises_a_world_file(capsys):
    from rcnav.mjcf.worlds import __file__ as folder

    path = str(Path(folder).parent / "maze64_moving.toml")
    assert main(["worlds", path]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{path}:" and "6.60 x 6.60 m, 33 x 33 cells of 0.2 m" in out[1]
    assert "64 location points (classes 0..63), 0 targets; reachable from the start: 64 points, 0 targets" in out[2]
    assert out[-1].strip() == "11 obstacles (11 patrol)"


def test_show_and_export_world(tmp_path):
    png, xml = tmp_path / "w.png", tmp_path / "w.xml"
    assert main(["show-world", "symmetric29", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert main(["export-world", "corridor", "--out", str(xml)]) == 0
    assert "<mujoco" in xml.read_text()


def test_generate_writes_a_store(tmp_path, capsys):
    out = tmp_path / "s.zarr"
    assert main(["generate", "--world", "corridor", "--steps", "500", "--chunk-steps", "200",
                 "--out", str(out), "--quiet", "--no-full-rate"]) == 0
    from rcnav.sim.dataset import open_dataset
    ds = open_dataset(out)
    assert len(ds) == 5
    with pytest.raises(Exception):
        open_dataset(out, "full")
    figures = ds.attrs["exploration"]                 # written with the store
    assert figures["n_locations"] == 0 and figures["visited_per_third"] == [0, 0, 0]
    assert main(["explore", str(out)]) == 0
    assert "0 of 0 locations visited" in capsys.readouterr().out


BAD_WORLD = 'name = "b"\ncell_size = 0.2\nlayout = """\n####\n#S.#\n#.##\n"""\n'


@pytest.mark.parametrize("args, field", [
    (["generate", "--world", "atlantis", "--steps", "100"], "atlantis"),
    (["generate", "--world", "maze64", "--steps", "150"], "'steps' = 150"),
    (["generate", "--world", "maze64", "--steps", "200", "--chunk-steps", "150"], "'chunk_steps' = 150"),
    (["generate", "--world", "maze64", "--steps", "500", "--kidnap", "200:99"], "kidnap[0].location"),
    (["generate", "--world", "maze64", "--steps", "500", "--kidnap", "250:3"], "kidnap[0].step"),
    (["generate", "--world", "{bad}", "--steps", "100"], "layout"),
    (["generate", "--world", "maze64", "--steps", "100", "--config", "{cfg}"], "'speed'"),
    (["generate", "--world", "maze64", "--steps", "100", "--config", "{missing}"], "not found"),
    (["show-world", "atlantis"], "atlantis"),
    (["generate", "--world", "maze64", "--steps", "500", "--kidnap", "x:y"], "--kidnap"),
])
def test_bad_input_one_line_nothing_written(tmp_path, capsys, args, field):
    bad = tmp_path / "bad.toml"
    bad.write_text(BAD_WORLD)
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("[rollout]\nspeed = 3\n")
    args = [a.format(bad=bad, cfg=cfg, missing=tmp_path / "none.toml") for a in args]
    out = tmp_path / "out"
    assert main(args + ["--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rcnav: error:") and "\n" not in err and field in err
    assert not out.exists()


def test_existing_output_is_kept(tmp_path, capsys):
    out = tmp_path / "keep.png"
    out.write_bytes(b"precious")
    assert main(["show-world", "maze64", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert out.read_bytes() == b"precious"


@pytest.mark.subprocess
def test_no_traceback_from_the_console_script(tmp_path):
    run = subprocess.run([sys.executable, "-m", "rcnav.analysis.cli", "generate", "--world", "maze64",
                          "--steps", "-5", "--out", str(tmp_path / "x")], capture_output=True, text=True)
    assert run.returncode == 2 and "Traceback" not in run.stderr and "--steps" in run.stderr
