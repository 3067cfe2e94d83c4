"""The installed mujoco / mujoco-mjx pair works together: a fast check that runs before
the long MJX tests (a mismatched pair, mujoco 4.1.0 with mujoco-mjx 3.17.0, failed every
MJX path with an AttributeError from inside ``mjx.put_model``)."""

import os
import subprocess
import sys

import jax
import mujoco
import numpy as np
import pytest

from rcnav.sim.mjx_import import MjxVersionError, check_pair, installed_pair, load_mjx, release

# The parts of rcnav's robot that MJX must handle: a planar base (slide, slide, hinge),
# a sphere chassis, a box wall, a rangefinder and a touch sensor, velocity actuators.
TINY = """
<mujoco>
  <option timestep="0.02" integrator="implicitfast"/>
  <asset><material name="m"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" contype="0" conaffinity="0" material="m"/>
    <geom name="wall" type="box" pos="0.6 0 0.1" size="0.1 0.5 0.1" material="m"/>
    <body name="robot" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0" armature="1"/>
      <joint name="y" type="slide" axis="0 1 0" armature="1"/>
      <joint name="yaw" type="hinge" axis="0 0 1" armature="1"/>
      <geom name="chassis" type="sphere" size="0.1" mass="1" material="m"/>
      <site name="ray" pos="0.1 0 0" zaxis="1 0 0"/>
      <site name="touch" pos="0.1 0 0" size="0.03"/>
    </body>
  </worldbody>
  <actuator>
    <velocity joint="x" kv="10"/>
    <velocity joint="yaw" kv="10"/>
  </actuator>
  <sensor>
    <rangefinder site="ray"/>
    <touch site="touch"/>
  </sensor>
</mujoco>
"""


def test_release_lines():
    assert release("4.1.0") == (4, 1) and release("4.1.0.dev3") == (4, 1)
    check_pair("4.1.0", "4.1.2")                    # one release line
    with pytest.raises(MjxVersionError, match=r"mujoco 4\.1\.0 and mujoco-mjx 3\.17\.0"):
        check_pair("4.1.0", "3.17.0")
    with pytest.raises(MjxVersionError, match="mujoco-mjx==4.2"):
        check_pair("4.2.0", "4.1.0")
    with pytest.raises(MjxVersionError, match="cannot read"):
        check_pair("4", "4.1.0")


def test_installed_pair_is_one_release():
    mujoco_version, mjx_version = installed_pair()
    assert mujoco_version == mujoco.__version__
    check_pair(mujoco_version, mjx_version)


@pytest.mark.mjx
def test_mjx_puts_and_steps_like_c_mujoco():
    """Put a model with every kind of part rcnav uses, step it 50 times in MJX and in C
    MuJoCo from the same controls: the same trajectory and readings within float32."""
    mjx = load_mjx()
    model = mujoco.MjModel.from_xml_string(TINY)
    data = mujoco.MjData(model)
    data.ctrl[:] = (0.5, 0.3)
    mx = mjx.put_model(model)
    dx = mjx.make_data(mx).replace(ctrl=jax.numpy.asarray(data.ctrl, jax.numpy.float32))
    step = jax.jit(mjx.step)
    for _ in range(50):
        mujoco.mj_step(model, data)
        dx = step(mx, dx)
    np.testing.assert_allclose(np.asarray(dx.qpos), data.qpos, atol=1e-4)
    assert 0.0 < data.sensordata[0] < 0.6               # the wall is in front, in range
    np.testing.assert_allclose(np.asarray(dx.sensordata), data.sensordata, atol=1e-3)


@pytest.mark.subprocess
def test_cli_names_a_mismatched_pair_in_one_line(tmp_path):
    """With mujoco-mjx reported as another release, ``rcnav generate --backend mjx`` stops
    with one line naming both versions, before MJX is imported, and writes nothing."""
    script = (
        "import importlib.metadata as md, sys\n"
        "real = md.version\n"
        "md.version = lambda name: '3.17.0' if name == 'mujoco-mjx' else real(name)\n"
        "from rcnav.analysis.cli import main\n"
        "code = main(sys.argv[1:])\n"
        "assert 'mujoco.mjx' not in sys.modules\n"
        "sys.exit(code)\n")
    out = tmp_path / "out"
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", script, "generate", "--world", "corridor", "--steps", "200",
                           "--chunk-steps", "200", "--batch", "2", "--backend", "mjx", "--out", str(out)],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("rcnav: error: mujoco ") and proc.stderr.count("\n") == 1, proc.stderr
    assert f"mujoco {mujoco.__version__} and mujoco-mjx 3.17.0" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists() or not any(out.iterdir())
