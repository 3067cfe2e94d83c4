"""Every world compiles in C MuJoCo and in MJX; walls are merged into few boxes."""

import jax
import mujoco
import numpy as np
import pytest

from rcnav import mjcf
from rcnav.mjcf import constants as C
from rcnav.sim.mjx_import import load_mjx


@pytest.mark.mjx
@pytest.mark.slow
@pytest.mark.parametrize("name", mjcf.world_names())
def test_compiles_in_mujoco_and_mjx(name):
    spec = mjcf.load_world(name)
    model = mjcf.compile_model(spec)
    ids = mjcf.model_ids(model)
    assert model.nq == 3 and model.nu == 2
    assert model.nsensor == 2 * C.N_RAYS
    assert len(ids.target_mocap) == len(spec.target_points)
    assert len(ids.obstacle_mocap) == len(spec.obstacles)
    n_wall_cells = sum(line.count("#") for line in spec.layout)
    assert (ids.geom_class == C.CLASS_WALL).sum() < n_wall_cells / 4
    mjx = load_mjx()
    mx = mjx.put_model(model)
    dx = jax.jit(mjx.forward)(mx, mjx.make_data(mx))    # eager, it would compile op by op
    assert np.all(np.isfinite(np.asarray(dx.qpos)))


def test_exported_xml_reloads(tmp_path):
    spec = mjcf.load_world("maze64_moving")
    path = tmp_path / "maze.xml"
    path.write_text(mjcf.to_xml(spec))
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.ngeom == mjcf.compile_model(spec).ngeom
    assert model.nkey == 1
