"""MJX's movers (targets, dynamic obstacles) as geoms of the world body (``backend_mjx.
mjx_model``, the default) against MJX's own mocap bodies: the same rollouts up to float32 rounding,
contacts with the obstacles included, and a moving world's step without the scatters
its mocap bodies cost (``tests/test_mjx_equals_c.py`` checks both against C MuJoCo)."""

import copy
import dataclasses
import re

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from rcnav.mjcf import compile_model, load_world, model_ids
from rcnav.mjcf.spec import ObstacleSpec
from rcnav.mjcf.world import LS_ITERATIONS, mocap_geoms
from rcnav.sim import solve_mjx
from rcnav.sim.backend_mjx import MjxRollout, mjx_model
from rcnav.sim.config import RolloutConfig
from rcnav.sim.mjx_import import load_mjx
from rcnav.sim.world import make_world

pytestmark = [pytest.mark.slow, pytest.mark.mjx]   # not in the fast subset (-m 'not slow')

STEPS = 1000
# open loop: straight ahead for 200 steps, then a turn, so robots from random starts run
# into walls and boxes
STEERING = np.where(np.arange(STEPS) % 250 < 200, 0.0, 2.0).astype(np.float32)


def movers_world():
    """corridor_blink (two targets, a blinking block) plus a box patrolling its right-hand
    room: every kind of mover in one small world."""
    spec = load_world("corridor_blink")
    patrol = ObstacleSpec(kind="patrol", p0=(3.7, 1.8), p1=(3.7, 3.0), half_size=(0.1, 0.1), speed=0.04)
    return make_world(dataclasses.replace(spec, name="corridor_movers", obstacles=spec.obstacles + (patrol,)))


def run(world, movers: str, ls_iterations: int | None = None, *, seed: int = 3, batch: int = 8,
        compact_solve: bool = True):
    """Two chunks of ``STEPS // 2`` open-loop steps of a batch from random starts: (full-rate
    records and resets of each chunk, the carries after them)."""
    config = RolloutConfig(world="corridor_blink", steps=STEPS, chunk_steps=STEPS // 2, seed=seed, start="random")
    runner = MjxRollout(world, config, batch, movers=movers, compact_solve=compact_solve)
    assert (runner.physics_step is solve_mjx.step) == (compact_solve and solve_mjx.compacts(mjx_model(world, movers)))
    if ls_iterations is not None:      # the same model with another line-search cap
        runner.model = runner.model.replace(opt=runner.model.opt.replace(ls_iterations=ls_iterations))
    carry, out = runner.initial_carry(), []
    for start in (0, STEPS // 2):
        carry, (full, _, resets) = runner.run_chunk(carry, start, STEPS // 2, full_rate=True,
                                                    steering=STEERING[start:start + STEPS // 2])
        out.append((jax.device_get(full), np.asarray(resets)))
    return out, runner.carry_to_host(carry)


def random_robots(world, n: int, seed: int, velocities: bool = False):
    """(qpos (n, nq)[, qvel (n, 3)]) float32: robots at uniform random positions and headings
    over the world (and random velocities), many of them pressing on walls and boxes."""
    rng = np.random.default_rng(seed)
    qpos = np.repeat(world.model.key_qpos[0][None], n, 0)
    qpos[:, :2] = rng.uniform(0.1, np.asarray(world.spec.size) - 0.1, (n, 2))
    qpos[:, 2] = rng.uniform(-np.pi, np.pi, n)
    if not velocities:
        return jnp.asarray(qpos, jnp.float32)
    qvel = rng.normal(size=(n, 3)) * [0.3, 0.3, 1.0]
    return jnp.asarray(qpos, jnp.float32), jnp.asarray(qvel, jnp.float32)


def assert_rollouts_within_rounding(chunks_a, chunks_b) -> None:
    """The same restarts and discrete readings to the bit, poses within 1e-4 m and distances
    within 1e-3: two rollouts apart by float32 rounding only."""
    for (full_a, resets_a), (full_b, resets_b) in zip(chunks_a, chunks_b):
        np.testing.assert_array_equal(resets_a, resets_b)
        for key in ("colour", "contact", "location", "event", "targets", "obstacles", "steering"):
            np.testing.assert_array_equal(full_a[key], full_b[key], err_msg=key)
        np.testing.assert_allclose(full_a["pose"], full_b["pose"], rtol=0, atol=1e-4)
        np.testing.assert_allclose(full_a["distance"], full_b["distance"], rtol=0, atol=1e-3)


def test_geoms_agree_with_mocap_bodies():
    # The two programs differ in shape (2 bodies against 6), so XLA rounds some float32
    # sums in another order: the poses part by float32 rounding only (measured 3.9e-6 m
    # over these 8,000 robot-steps, contacts with walls and boxes included), and every
    # discrete reading, each mover's pose and the restarts are the same to the bit.
    world = movers_world()
    (chunks_m, carry_m), (chunks_g, carry_g) = run(world, "mocap"), run(world, "geoms")
    assert_rollouts_within_rounding(chunks_m, chunks_g)
    for a, b in zip(carry_m, carry_g):
        assert a.keys() == b.keys()
        for key in a:
            if np.issubdtype(np.asarray(a[key]).dtype, np.floating):
                np.testing.assert_allclose(a[key], b[key], rtol=1e-5, atol=1e-3, err_msg=key)
            else:
                np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    touching = np.concatenate([full["contact"] for full, _ in chunks_m], axis=1).sum(-1) > 0
    obstacles = np.concatenate([full["obstacles"] for full, _ in chunks_m], axis=1)
    pose = np.concatenate([full["pose"] for full, _ in chunks_m], axis=1)
    gap = np.linalg.norm(obstacles[..., :2] - pose[..., None, :2], axis=-1)
    near = (gap < 0.3) & (obstacles[..., 2] > 0)
    assert (touching & near[..., 1]).sum() > 20, "no contact with the patrolling box"
    assert np.unique(np.concatenate([full["targets"] for full, _ in chunks_m], axis=1)).size > 1   # captures


def test_line_search_cap_changes_no_bit():
    # mjcf.build_mjcf caps the Newton line search at LS_ITERATIONS iterations (MJX
    # scans them all for every robot whenever one touches): MuJoCo's default 50 gives the
    # same rollouts to the bit, so the searches here stop well before the cap
    world = movers_world()
    assert world.model.opt.ls_iterations == LS_ITERATIONS < 50
    (capped, carry_c), (default, carry_d) = run(world, "geoms"), run(world, "geoms", ls_iterations=50)
    for (full_c, resets_c), (full_d, resets_d) in zip(capped, default):
        np.testing.assert_array_equal(resets_c, resets_d)
        for key in full_c:
            np.testing.assert_array_equal(full_c[key], full_d[key], err_msg=key)
    for a, b in zip(carry_c, carry_d):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    touching = np.concatenate([full["contact"] for full, _ in capped], axis=1).sum(-1) > 0
    assert touching.sum() > 500


def test_geoms_model_is_the_static_world_with_the_same_geoms(worlds):
    world = worlds("maze64_moving")
    model = mjx_model(world)
    # the world body and the robot's chassis: the robot's attachment frame is fused away
    # (mjcf.build_mjcf), so every body-tree pass of MJX sums over the one moving body
    assert model.nmocap == 0 and model.nbody == worlds("maze64").model.nbody == 2
    assert [model.body(b).name for b in range(model.nbody)] == ["world", "robot/chassis"]
    np.testing.assert_array_equal(model.geom_type, world.model.geom_type)
    np.testing.assert_array_equal(model.geom_size, world.model.geom_size)
    movers = world.ids.mocap_geom
    assert len(movers) == world.model.nmocap == 11
    np.testing.assert_array_equal(model.geom_bodyid[movers], 0)
    # each mover geom starts where its mocap body starts
    order = np.argsort(world.model.body_mocapid[world.model.body_mocapid >= 0])
    np.testing.assert_array_equal(model.geom_pos[movers], world.model.body_pos[world.model.body_mocapid >= 0][order])
    # MJX's sensor pass is off in the stepped model (sim.touch_mjx reads the touch sensors),
    # and otherwise a world where nothing moves steps its own model
    sensor = mujoco.mjtDisableBit.mjDSBL_SENSOR
    assert model.opt.disableflags & sensor and not world.model.opt.disableflags & sensor
    static = mjx_model(worlds("maze64"))
    assert static is not worlds("maze64").model and static.opt.disableflags == sensor
    np.testing.assert_array_equal(static.geom_pos, worlds("maze64").model.geom_pos)
    assert mjx_model(world, "mocap") is world.model       # MJX's own movers and sensors: the reference
    # a model with other sensors (the exported MJCF's rangefinders) keeps them and MJX's sensor pass
    exported = dataclasses.replace(worlds("maze64"), model=compile_model(worlds("maze64").spec))
    kept = mjx_model(exported)
    assert not kept.opt.disableflags & sensor
    np.testing.assert_array_equal(kept.sensor_type, exported.model.sensor_type)
    # the marker sites (locations, events) are left out: the robot's sites are the only ones
    assert world.model.nsite == 35 + 64 and model.nsite == static.nsite == 35
    assert np.all(model.site_bodyid == model.body("robot/chassis").id)
    with pytest.raises(ValueError, match="movers = 'bodies'"):
        mjx_model(world, "bodies")


def test_mjx_model_takes_the_world_models_options_and_refuses_another_model(worlds):
    world = worlds("maze64")
    edited = copy.copy(world.model)
    edited.opt.iterations, edited.opt.impratio = 7, 3.0
    model = mjx_model(dataclasses.replace(world, model=edited))
    assert (model.opt.iterations, model.opt.impratio) == (7, 3.0)
    # a model that is not the spec's (another world's geoms and sites) is refused
    with pytest.raises(ValueError, match="'maze64': its MJX model .* does not match"):
        mjx_model(dataclasses.replace(world, model=worlds("maze64_moving").model))


def test_touch_readings_equal_mjx_sensor_pass(worlds):
    # sim.touch_mjx against MJX's own touch sensors on the same steps: 2,000 robots at random
    # poses and velocities, a few hundred of them pressing on walls and boxes
    from rcnav.sim.touch_mjx import TouchSites, touch_readings
    mjx = load_mjx()
    world = worlds("maze64_moving")
    sites, model = TouchSites.build(world.model, world.ids.touch_adr), mjx.put_model(world.model)
    qpos, qvel = random_robots(world, 2000, seed=0, velocities=True)
    reset = mujoco.MjData(world.model)

    def step(q, v):
        d = mjx.make_data(model).replace(qpos=q, qvel=v, mocap_pos=jnp.asarray(reset.mocap_pos, jnp.float32),
                                         mocap_quat=jnp.asarray(reset.mocap_quat, jnp.float32))
        d = mjx.step(model, d)
        return d.sensordata[world.ids.touch_adr], touch_readings(sites, d)

    want, got = map(np.asarray, jax.jit(jax.vmap(step))(qpos, qvel))
    assert (want.sum(-1) > 0).sum() > 300
    np.testing.assert_array_equal(got > 0, want > 0)            # the contact readings
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=0)    # the forces, to the sums' rounding


def test_disabled_flags_carry_over(worlds):
    import copy
    import dataclasses
    world = worlds("maze64_moving")
    model = copy.copy(world.model)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert mjx_model(dataclasses.replace(world, model=model)).opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_mocap_geoms_refuse_a_geom_off_the_body_origin(worlds):
    spec = mujoco.MjSpec.from_string(
        '<mujoco><worldbody><body name="box" mocap="true" pos="1 1 0">'
        '<geom type="box" size=".1 .1 .1" pos=".05 0 0"/></body></worldbody></mujoco>')
    with pytest.raises(ValueError, match="mocap body 'box': needs exactly one geom at its origin"):
        mocap_geoms(spec.compile())
    ids = model_ids(compile_model(worlds("maze64_moving").spec, rangefinders=False))
    np.testing.assert_array_equal(ids.mocap_geom, worlds("maze64_moving").ids.mocap_geom)


def scatters(world) -> int:
    config = RolloutConfig(world=world.spec.name, steps=200, chunk_steps=200)
    r = MjxRollout(world, config, 2)
    text = r.chunk_fn.lower(r.model, r.params, r.start, r.initial_carry(), r.keys, jnp.int32(0),
                            jnp.asarray(r._kidnap_schedule(0, 200)), None, length=200, full_rate=False).as_text()
    return len(re.findall(r"stablehlo\.scatter", text))


def test_a_moving_world_steps_with_the_static_worlds_scatters(worlds):
    # MJX's mocap kinematics and the extra bodies' subtree sums are scatters (slow on a GPU
    # in their deterministic form); with the movers as world geoms none is left over
    assert scatters(worlds("maze64_moving")) == scatters(worlds("maze64"))
