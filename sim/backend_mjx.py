"""MJX backend: a batch of rollouts, vmapped over seeds, ``lax.scan`` over time, in chunks.

The step for one robot is ``step.control_step`` with jax.numpy and :class:`MjxPhysics`,
the same function the C backend runs with numpy: the rays are cast in one pass of
``mjx.ray``'s intersection functions over the geoms within sensor range (``rays_mjx``:
distance and hit geom, equal to ``mjx.ray``'s readings), touch readings from the step's
contacts (``touch_mjx``: MuJoCo's touch-sensor sums without MJX's sensor pass). Batch
element ``b`` uses seed ``config.seed + b``: its noise is the C backend's for that seed
(``noise.block_noise``), so the two backends agree within float32 error. Targets and
dynamic obstacles are stepped as geoms of the world body (``mjx_model``), the same
rollouts as MJX's mocap bodies give up to float32 rounding, without their scatters. Each chunk is
resampled on the device; while the host writes chunk k, the device already computes chunk
k + 1 (JAX's asynchronous dispatch).

The physics guard is the C backend's (``step``): an element whose state is not finite, or
whose speed exceeds ``step.MAX_SPEED``, is put back to the start state (its agent state too)
before it senses anything, so no NaN reaches a record; the steps of such resets are
reported per element. The carry of a chunk (``carry.to_carry``'s fields) is returned to the
host with it, for resuming.
"""

from __future__ import annotations

from functools import partial
from typing import Iterator

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from rcnav import mjcf

from . import agent as A
from . import solve_mjx
from .carry import CARRY_FIELDS, BatchChunk, from_carry, to_carry
from .config import RolloutConfig
from .mjx_import import load_mjx
from .noise import block_noise, rollout_key
from .rays_mjx import RayCandidates, cast, world_regions
from .resample import resample_records
from .start import start_pose
from .step import Physics, StepInputs, control_step
from .touch_mjx import TouchSites, reads_touch_only, touch_readings
from .world import SimWorld




def put(x, index: np.ndarray, value):
    """``x.at[index].set(value)`` for a static, duplicate-free ``index``. Where the index is
    a contiguous range (the robot's qpos, dofs and actuators and the mocap bodies are) the
    result is concatenated from slices, so no scatter reaches XLA, vmapped or not (under
    the deterministic-ops flag a GPU scatter may take its slow deterministic form); else a
    scatter marked unique, which needs no such form."""
    index = np.asarray(index)
    if not len(index):
        return x
    if np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        lo, hi = int(index[0]), int(index[0]) + len(index)
        return jnp.concatenate([x[:lo], jnp.asarray(value, x.dtype), x[hi:]])
    if len(np.unique(index)) != len(index):
        raise ValueError(f"index {index.tolist()}: has duplicates")
    return x.at[index].set(value, unique_indices=True)


def batch_sharding(batch: int):
    """A sharding of a leading batch axis over all devices, or None (one device, or a batch
    the devices do not divide)."""
    devices = jax.devices()
    if len(devices) < 2 or batch % len(devices):
        return None
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))


# the physics options (``MjOption``) the MJX model takes over from the world model
OPTIONS = ("timestep", "impratio", "tolerance", "ls_tolerance", "noslip_tolerance", "ccd_tolerance",
           "sleep_tolerance", "gravity", "wind", "magnetic", "density", "viscosity", "o_margin", "o_solref",
           "o_solimp", "o_friction", "integrator", "cone", "jacobian", "solver", "iterations", "ls_iterations",
           "noslip_iterations", "ccd_iterations", "sdf_initpoints", "sdf_iterations", "disableflags",
           "enableflags", "disableactuator", "fricmix", "solmix")


def mjx_model(world: SimWorld, movers: str = "geoms") -> mujoco.MjModel:
    """The model MJX steps for ``world``: its own (``movers="mocap"``: MJX's mocap bodies and
    sensor pass, the tests' reference), or (``"geoms"``, the default) one compiled without
    the location and event marker sites and with its targets and dynamic obstacles as geoms
    of the world body, placed each step through the robot's own copy of ``geom_pos``. Where
    the world's only sensors are touch sensors (``touch_from_contacts``), the model's sensor
    stage is off and ``touch_mjx`` gives them.

    With mocap bodies MJX's kinematics writes their poses into the body poses with
    scatters (``xpos.at[body_mocapid >= 0].set``) and sums the extra bodies' subtrees
    (centre of mass, composite inertia, bias forces) with more: on a GPU, in their
    deterministic form, most of a moving world's step. As world geoms the model has the
    static world's two bodies (the world and the chassis); its geoms, their ids and
    properties and its sensors are the world model's (checked here), and each mover geom sits
    where its mocap body's ``mocap_pos`` puts it (``model_ids.mocap_geom``: one geom at the
    body's origin, unrotated). The marker sites only show the world in viewers and videos;
    MJX's kinematics would pose each of them at every step (maze64's 64 locations are 64 of
    its 99 sites; on an H200 posing the sites took 3.4 of the step's 35.4 ns per env-step), so
    the robot's are the only sites left, in their order. The model is compiled from the
    world's spec: its options are the world model's (copied), other edits made to
    ``world.model`` after compiling do not reach it."""
    if movers not in mjcf.MOVERS:
        raise ValueError(f"movers = {movers!r}: must be one of {mjcf.MOVERS}")
    own = world.model
    if movers == "mocap":
        return own
    rangefinders = bool(np.any(own.sensor_type == mujoco.mjtSensor.mjSENS_RANGEFINDER))   # as compiled
    model = mjcf.compile_model(world.spec, rangefinders=rangefinders, movers="geoms", markers=False)

    def sites(m, ids):
        return [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, int(i)) for i in ids]

    robot_sites = np.flatnonzero(own.site_bodyid == world.ids.robot_body)
    same = model.ngeom == own.ngeom and all(
        np.array_equal(getattr(model, f), getattr(own, f))
        for f in ("geom_type", "geom_size", "geom_group", "geom_contype", "geom_conaffinity", "geom_rgba",
                  "geom_friction", "geom_solref", "geom_solimp", "geom_condim", "geom_matid"))
    same &= model.nsensordata == own.nsensordata and all(
        np.array_equal(getattr(model, f), getattr(own, f)) for f in ("sensor_type", "sensor_adr"))
    same &= np.array_equal(model.sensor_objtype, own.sensor_objtype)
    on_site = own.sensor_objtype == mujoco.mjtObj.mjOBJ_SITE
    same &= sites(model, model.sensor_objid[on_site]) == sites(own, own.sensor_objid[on_site])
    same &= sites(model, range(model.nsite)) == sites(own, robot_sites)
    same &= all(np.array_equal(getattr(model, f), getattr(own, f)[robot_sites])
                for f in ("site_type", "site_size", "site_pos", "site_quat"))
    if not same or model.nmocap or model.nbody != own.nbody - own.nmocap:
        raise ValueError(f"world {world.spec.name!r}: its MJX model (movers as geoms, no markers) does not "
                         "match its model's geoms, sensors and robot sites")
    for option in OPTIONS:                                  # as set on the world model
        setattr(model.opt, option, getattr(own.opt, option))
    return without_sensor_pass(model) if touch_from_contacts(own) else model


def touch_from_contacts(model: mujoco.MjModel) -> bool:
    """Whether MJX steps ``model`` with its sensor pass off and ``touch_mjx`` gives its
    sensors: they are touch sensors only, and its own sensor stage is on."""
    return reads_touch_only(model) and not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SENSOR


def without_sensor_pass(model: mujoco.MjModel) -> mujoco.MjModel:
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR          # touch_mjx reads them
    return model


class MjxPhysics(Physics):
    """The MJX side of ``step.control_step``: pure functions of an ``mjx.Data``; the model and
    the start state are the chunk program's (traced) arguments.

    ``movers`` (``mjx_model``): ``"geoms"``: ``data.mocap_pos`` keeps the world model's
    mocap poses (the carry is the C backend's), the rays see them through ``geom_xpos``
    written directly (the rays never see the robot's own geoms, so its kinematics waits
    for the physics step), and the step's model has them in ``geom_pos``. ``"mocap"``:
    MJX's own way, a kinematics pass after placing them, the reference of the tests.
    ``touch_sites``: the touch readings come from ``touch_mjx`` after each step (the stepped
    model's sensor pass is off), or, None, from MJX's sensor pass. ``physics_step``:
    ``mjx.step`` (None) or ``solve_mjx.step`` (its solve only for the robots that need it)."""

    def __init__(self, mjx, ids, m, start, ray_pass, movers: str = "geoms", touch_sites: TouchSites | None = None,
                 physics_step=None):
        self.mjx, self.ids, self.m, self.start, self.ray_pass = mjx, ids, m, start, ray_pass
        self.movers, self.touch_sites = movers, touch_sites
        self.physics_step = physics_step or mjx.step

    def restart(self, data, state, ok):
        return jax.tree.map(lambda now, fresh: jnp.where(ok, now, fresh), (data, state), self.start)

    def move_to(self, data, xy, moved):
        return data.replace(qpos=put(data.qpos, self.ids.qpos_adr[:2], xy))     # xy: chosen by ``moved``

    def place(self, data, target_mocap, obstacle_mocap):
        mocap = data.mocap_pos
        if len(self.ids.target_mocap):
            mocap = put(mocap, self.ids.target_mocap, target_mocap)
        if len(self.ids.obstacle_mocap):
            mocap = put(mocap, self.ids.obstacle_mocap, obstacle_mocap)
        data = data.replace(mocap_pos=mocap)
        if self.movers == "mocap":
            return self.mjx.kinematics(self.m, data)
        return data.replace(geom_xpos=put(data.geom_xpos, self.ids.mocap_geom, mocap))

    def cast(self, data, origin, directions):
        return self.ray_pass(self.m, data, origin, directions)

    def advance(self, data, base_velocity, wheels):
        data = data.replace(qvel=put(data.qvel, self.ids.dof_adr, base_velocity),
                            ctrl=put(data.ctrl, self.ids.wheel_act, wheels))
        m = self.m
        if self.movers == "geoms" and len(self.ids.mocap_geom):
            m = m.replace(geom_pos=put(m.geom_pos, self.ids.mocap_geom, data.mocap_pos))
        return sensed(self.touch_sites, self.ids, self.physics_step(m, data))


def sensed(touch: TouchSites | None, ids, data):
    """``data`` with its touch readings (``touch_mjx``) where the stepped model's sensor
    stage is disabled (``touch`` given); else as MJX's sensor pass left it."""
    if touch is None:
        return data
    return data.replace(sensordata=put(data.sensordata, ids.touch_adr, touch_readings(touch, data)))


class MjxRollout:
    """Compiled chunk function of one world, config and batch size."""

    def __init__(self, world: SimWorld, config: RolloutConfig, batch: int, movers: str = "geoms",
                 compact_solve: bool = True):
        """``compact_solve``: the constraint solve of a step only for the elements that
        need it, the collision culls and the inertia's factor without library calls
        (``solve_mjx``, ``forward_mjx``; ``mjx.step`` within float32 rounding) where ``solve_mjx.compacts``
        the model and the batch is on one device; False: ``mjx.step`` (the benchmarks'
        reference)."""
        self.mjx = mjx = load_mjx()
        self.world, self.config, self.batch, self.movers = world, config, batch, movers
        p = world.params
        if not config.noise:
            p = p._replace(noise_sigma=np.float32(0.0))
        self.params = jax.tree.map(jnp.asarray, p)
        model = mjx_model(world, movers)
        self.model = mjx.put_model(model)
        # the touch readings from the contacts where mjx_model turned the sensor pass off
        self.touch_sites = (TouchSites.build(model, world.ids.touch_adr)
                            if touch_from_contacts(world.model) and not touch_from_contacts(model) else None)
        self.n_obstacles = p.obstacle_p0.shape[0]
        # the batch axis is split over every visible device (when it divides evenly): the
        # elements never interact, so XLA partitions the vmapped chunk without communication
        self.sharding = batch_sharding(batch)
        # the compacted solve gathers across the batch: one device only (split, each device
        # would gather from the others)
        compact = compact_solve and solve_mjx.compacts(model) and self.sharding is None
        self.physics_step = solve_mjx.step if compact else mjx.step
        self.keys = self._spread(jax.vmap(rollout_key)(config.seed + jnp.arange(batch, dtype=jnp.uint32)))
        rays = RayCandidates.build(world.model, world.ids.robot_body,
                                   float(world.spec.robot.radius + world.spec.sensors.range),
                                   world_regions(world))
        self.ray_pass = partial(cast, rays)      # (m, data, pnt, vecs) -> (dist, geom)
        self.points = jnp.asarray(np.array(world.spec.location_points, np.float32).reshape(-1, 2))
        # model and params are arguments, not constants baked into the program: compiling is
        # faster and one compiled program serves every seed and config of a world and shape.
        # Sharded, every output keeps the batch sharding: XLA left 17 of the carry's leaves
        # replicated, so the second chunk's inputs differed and compiled a second program
        self.chunk_fn = jax.jit(self._chunk, static_argnames=("length", "full_rate"),
                                **({} if self.sharding is None else {"out_shardings": self.sharding}))

        # the paper's start is one state for all elements; random starts are one per element
        self.per_element = config.start != "paper"
        self.start = self._start_state()
        if self.sharding is not None:      # the model, params and start state on every device
            everywhere = jax.sharding.NamedSharding(self.sharding.mesh, jax.sharding.PartitionSpec())
            self.model, self.params = jax.device_put((self.model, self.params), everywhere)
            self.start = self._spread(self.start) if self.per_element else jax.device_put(self.start, everywhere)

    def _start_state(self):
        """(data, agent state) of one robot at the keyframe ``start``, or with ``start =
        "random"`` of every element at its own start pose (``sim.start``), batch axis first."""
        mjx, ids = self.mjx, self.world.ids
        qpos = np.asarray(self.world.model.key_qpos[0], np.float32)
        if self.per_element:
            qpos = np.repeat(qpos[None], self.batch, axis=0)
            qpos[:, ids.qpos_adr] = [start_pose(self.world.spec, self.config.seed + b, self.config.start)
                                     for b in range(self.batch)]
        qpos = jnp.asarray(qpos)

        reset = mujoco.MjData(self.world.model)       # the world model's mocap poses, as MuJoCo resets them
        mocap = {k: jnp.asarray(getattr(reset, k), jnp.float32) for k in ("mocap_pos", "mocap_quat")}

        @jax.jit           # eager, mjx.forward would dispatch (and compile) op by op: tens of seconds
        def start(m, qpos):
            # the world model's mocap poses in every model (MJX's kinematics reads them only with "mocap")
            def forward(q):
                return sensed(self.touch_sites, ids, mjx.forward(m, mjx.make_data(m).replace(qpos=q, **mocap)))
            return jax.vmap(forward)(qpos) if self.per_element else forward(qpos)

        return start(self.model, qpos), A.initial_state(jnp, self.params, qpos[..., ids.qpos_adr[:2]])

    def _spread(self, tree):
        """Puts ``tree`` on the device(s), committed like a chunk's outputs (an uncommitted
        input would make the first chunk compile a program of its own)."""
        return jax.device_put(tree, self.sharding or jax.devices()[0])

    def initial_carry(self):
        if self.per_element:
            return self._spread(self.start)
        return self._spread(jax.tree.map(lambda x: jnp.broadcast_to(x, (self.batch,) + x.shape), self.start))

    def carry_to_host(self, carry) -> list[dict]:
        """The carry of every element as named host arrays (``carry.to_carry``)."""
        data, state = jax.device_get(carry)
        return [to_carry({k: np.asarray(getattr(data, k))[b] for k in CARRY_FIELDS},
                         jax.tree.map(lambda x: np.asarray(x)[b], state)) for b in range(self.batch)]

    def carry_from_host(self, carries: list[dict]):
        """The inverse of :meth:`carry_to_host`, on the start state's structure."""
        parts = [from_carry(c) for c in carries]
        data0, state0 = self.initial_carry()
        data = data0.replace(**{k: jnp.asarray(np.stack([d[k] for d, _ in parts])).astype(getattr(data0, k).dtype)
                                for k in CARRY_FIELDS})
        state = A.AgentState(**{k: jnp.asarray(np.stack([getattr(a, k) for _, a in parts])).astype(
            getattr(state0, k).dtype) for k in A.AgentState._fields})
        return self._spread((data, state))

    def _step(self, m, p, start, carry, inputs):
        sim = MjxPhysics(self.mjx, self.world.ids, m, start, self.ray_pass, self.movers, self.touch_sites,
                         self.physics_step)
        data, state, record, reset = control_step(jnp, sim, p, self.config.controller, self.points, *carry,
                                                  StepInputs(*inputs))
        return (data, state), (record, reset)

    def _kidnap_schedule(self, start, length):
        kidnap = np.full(length, -1, np.int32)
        for step, location in self.config.kidnap:
            if start <= step < start + length:
                kidnap[step - start] = location
        return kidnap

    def _chunk(self, m, p, start_state, carry, keys, start, kidnap, steering, length: int,
               full_rate: bool):
        """A scan over the chunk's resampling blocks, each an inner scan over ``factor`` steps
        resampled to one sample at once: device memory holds one block of full-rate records
        per element (plus the chunk's samples), not the chunk's full-rate records, unless
        ``full_rate`` asks for them."""
        factor = self.config.resample_factor
        n_blocks = length // factor
        spec = self.world.spec
        per_block = jax.tree.map(lambda x: x.reshape((n_blocks, factor) + x.shape[1:]), (kidnap, steering))

        def one(carry_b, key, start_b):
            step = partial(self._step, m, p, start_b)       # the guard restarts an element at its start

            def block(carry_b, xs):
                b, (kidnap_b, steering_b) = xs
                noise = block_noise(key, start // factor + b, 1, factor, self.n_obstacles)
                carry_b, (records, resets) = jax.lax.scan(
                    step, carry_b, (noise.distance, noise.wander, noise.blink, noise.switch, kidnap_b,
                                    steering_b))
                full = dict(zip(A.StepRecord._fields, records))
                sample = resample_records(jnp, full, factor, len(spec.location_points), len(spec.events))
                sample = jax.tree.map(lambda x: x[0], sample)
                return carry_b, (full if full_rate else None, sample, resets)

            carry_b, (full, resampled, resets) = jax.lax.scan(block, carry_b, (jnp.arange(n_blocks), per_block))
            flat = partial(jax.tree.map, lambda x: x.reshape((length,) + x.shape[2:]))
            return carry_b, (None if full is None else flat(full), resampled, flat(resets))

        return jax.vmap(one, in_axes=(0, 0, 0 if self.per_element else None))(carry, keys, start_state)

    def run_chunk(self, carry, start: int, length: int, full_rate: bool, steering=None):
        """Dispatches one chunk (asynchronously); returns (carry, (full, resampled, resets)).

        ``steering``: (length,) scripted steering [deg] for every element (open loop), or None.
        """
        kidnap = jnp.asarray(self._kidnap_schedule(start, length))
        steering = None if steering is None else jnp.asarray(steering, jnp.float32)
        return self.chunk_fn(self.model, self.params, self.start, carry, self.keys, jnp.int32(start),
                             kidnap, steering, length=length, full_rate=full_rate)


def rollout_mjx(world: SimWorld, config: RolloutConfig, batch: int, start_chunk: int = 0,
                carries: list[dict] | None = None) -> Iterator[BatchChunk]:
    """Runs ``batch`` rollouts (seeds ``config.seed .. + batch - 1``) and yields them chunk by chunk.

    Args:
      start_chunk, carries: continue after chunk ``start_chunk - 1`` from the per-element
        carries saved with it (``BatchChunk.carry``).
    """
    runner = MjxRollout(world, config, batch)
    carry = runner.carry_from_host(carries) if carries is not None else runner.initial_carry()
    starts = list(range(0, config.steps, config.chunk_steps))[start_chunk:]

    def launch(start):
        return runner.run_chunk(carry, start, min(config.chunk_steps, config.steps - start), config.full_rate)

    pending = launch(starts[0]) if starts else None
    for k, start in enumerate(starts):
        carry, (full, resampled, resets) = pending
        if k + 1 < len(starts):
            pending = launch(starts[k + 1])      # dispatched before the host waits on this chunk
        resampled = jax.device_get(resampled)
        full = jax.device_get(full) if full is not None else None
        yield BatchChunk(start_chunk + k, full, resampled, np.asarray(resets),
                         runner.carry_to_host(carry))
