"""The installed package: one import name (rcnav) and a lazy top-level API whose names resolve."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.subprocess
@pytest.mark.slow
def test_wheel_adds_only_rcnav_at_top_level(tmp_path):
    """Builds the wheel of this checkout (setuptools from the index, as pyproject asks) and
    lists what it would put into site-packages."""
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(ROOT)],
                   check=True, capture_output=True, text=True, timeout=600)
    (wheel,) = tmp_path.glob("rcnav-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert top == {"rcnav", wheel.name.split("-")[0] + "-" + wheel.name.split("-")[1] + ".dist-info"}
    for package in ("mjcf", "sim", "reservoir", "analysis"):
        assert f"rcnav/{package}/__init__.py" in names
    assert "rcnav/mjcf/worlds/maze64.toml" in names           # the shipped worlds travel as data
    entry = zipfile.ZipFile(wheel).read(next(n for n in names if n.endswith("entry_points.txt"))).decode()
    assert "rcnav = rcnav.analysis.cli:main" in entry


@pytest.mark.subprocess
def test_import_is_light_and_every_name_resolves():
    """``import rcnav`` loads neither MuJoCo nor JAX; each public name then resolves."""
    code = ("import sys, rcnav\n"
            "heavy = sorted(m for m in ('jax', 'mujoco', 'zarr') if m in sys.modules)\n"
            "assert not heavy, heavy\n"
            "for name in rcnav.__all__: getattr(rcnav, name)\n"
            "assert issubclass(rcnav.mjcf.SpecError, rcnav.RcnavError)\n"
            "print('ok')\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd="/", timeout=300)
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr


def test_every_error_derives_from_rcnav_error():
    import rcnav
    from rcnav.analysis.cli import UserError
    from rcnav.analysis.import_data import ImportError_
    from rcnav.analysis.offscreen import RenderError
    from rcnav.analysis.train import TrainError
    from rcnav.mjcf.spec import SpecError
    from rcnav.reservoir.config import ReservoirConfigError
    from rcnav.sim.backend_c import PhysicsError
    from rcnav.sim.config import ConfigError
    from rcnav.sim.mjx_import import MjxVersionError
    from rcnav.sim.store import StoreError, StoreExistsError, StoreLockedError, StoreWriteError

    for error in (UserError, ImportError_, RenderError, TrainError, SpecError, ReservoirConfigError, PhysicsError,
                  ConfigError, MjxVersionError, StoreError, StoreExistsError, StoreLockedError, StoreWriteError):
        assert issubclass(error, rcnav.RcnavError), error
    assert issubclass(SpecError, ValueError) and issubclass(StoreError, RuntimeError)   # the built-ins kept
