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


def test_model_choices_leave_c_rollouts_unchanged():
    # build_mjcf fuses the robot's empty attachment frame into the world body (one body
    # fewer for MJX's body-tree passes) and caps the line search at LS_ITERATIONS
    # iterations (MJX scans all of them): with MuJoCo's defaults instead (frame kept, 50),
    # C MuJoCo's rollout is the same to the bit, open loop into walls and boxes
    from rcnav.sim.backend_c import rollout_c
    from rcnav.sim.config import RolloutConfig
    from rcnav.sim.params import world_params
    from rcnav.sim.world import SimWorld, make_world

    shipped = make_world("maze64_moving")
    root = mjcf.build_mjcf(shipped.spec, rangefinders=False)
    root.compiler.fusestatic = False
    root.option.ls_iterations = 50
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    ids = mjcf.model_ids(model)
    defaults = SimWorld(shipped.spec, model, ids, world_params(shipped.spec, ids, 100))
    assert (shipped.model.nbody, defaults.model.nbody) == (model.nbody - 1, model.nbody)
    assert shipped.model.body(shipped.ids.robot_body).name == "robot/chassis"
    assert shipped.model.opt.ls_iterations == mjcf.world.LS_ITERATIONS < 50
    config = RolloutConfig(world="maze64_moving", steps=6000, chunk_steps=6000, seed=2)
    # open loop (straight, then a turn): the robot runs into walls and boxes
    steering = np.where(np.arange(6000) % 250 < 200, 0.0, 2.0).astype(np.float32)
    a, b = (next(rollout_c(w, config, steering=steering)) for w in (shipped, defaults))
    assert a.full.keys() == b.full.keys() and a.resets == b.resets
    for key in a.full:
        np.testing.assert_array_equal(a.full[key], b.full[key], err_msg=key)
    assert (a.full["contact"].sum(-1) > 0).sum() > 1000
