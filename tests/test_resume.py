"""A generation killed with SIGKILL and run again with the same command continues from
its last committed chunk and ends byte-identical to an uninterrupted run."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rcnav.sim.config import RolloutConfig
from rcnav.sim.generate import generate
from rcnav.sim.store import MARKER, StoreExistsError

pytestmark = [pytest.mark.slow, pytest.mark.subprocess]   # not in the fast subset (-m 'not slow')

ARGS = ["--world", "corridor_blink", "--steps", "8000", "--chunk-steps", "1000", "--seed", "7", "--quiet"]


def digest(path: Path) -> dict:
    return {str(f.relative_to(path)): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(path.rglob("*")) if f.is_file()}


def cli(out, *extra):
    return [sys.executable, "-m", "rcnav.analysis.cli", "generate", *ARGS, "--out", str(out), *extra]


def committed(out: Path) -> int:
    try:
        return json.loads((out / MARKER).read_text())["committed_steps"]
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return -1


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "ref.zarr"
    subprocess.run(cli(out), check=True, capture_output=True)
    return digest(out)


@pytest.mark.parametrize("kill_after", [0, 2000, 5000])
def test_sigkill_then_resume_is_bit_identical(tmp_path, reference, kill_after):
    out = tmp_path / "k.zarr"
    proc = subprocess.Popen(cli(out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while committed(out) < kill_after and proc.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert committed(out) < 8000, "the run finished before it could be killed"
    again = subprocess.run(cli(out), capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert digest(out) == reference


def test_resume_refuses_another_command(tmp_path):
    out = tmp_path / "r.zarr"
    proc = subprocess.Popen(cli(out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while committed(out) < 1000 and proc.poll() is None:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    with pytest.raises(StoreExistsError, match="another command"):
        generate(RolloutConfig(world="corridor_blink", steps=8000, chunk_steps=1000, seed=8), out,
                 progress=False)
    assert os.path.exists(out / MARKER)
