"""An MJX step whose constraint solve, in a batch, runs only for the robots that need it.

MJX's solver (``mjx.solve``) is a while loop of Newton iterations, each with a full scan of
``ls_iterations`` line-search steps. Vmapped over a batch, the loop runs for every element
while any element is unsolved. A robot that touches nothing is solved before the first
iteration (its gradient is zero), so in a large batch the solver's cost is set by the
few robots touching something: late in a ``maze64_moving`` rollout 1e-4 to 7e-4 of the
element-steps have contacts (7 to 45 robots of 65,536 at each step), and the batch's rate
falls from 19.9 M to 13.1 M env-steps/s on an H100
(bench/results/chunk-drift-maze64_moving-h100.md).

:func:`step` is ``mjx.step`` for the models the simulators step (sensor pass off, touch
readings from ``touch_mjx``) with ``mjx.solve`` split at its while loop. Unbatched it is
``mjx.solve``'s computation. Under ``vmap`` (a ``custom_vmap`` rule) an element whose
constraint rows are all empty (no contact penetrates: MJX zeroes such a contact's rows) and
whose gradient is already below the tolerance is solved without ``mjx.solve``'s three
constraint contexts (``_free_start``: the warm start chosen by the Gauss cost, the forces
zero, the values those contexts give for empty rows); the other elements, at most ``capacity`` of
them, are gathered, started and iterated as in ``mjx.solve`` on that small batch, and the
results are gathered back (``searchsorted`` over the running count: gathers, no scatter).
More than ``capacity`` of them in one step start and iterate the whole batch, as MJX
does. Each element gets the values ``mjx.solve`` gives it: on the CPU the rollouts (records
and carries) are ``mjx.step``'s to the bit with MJX's inertia factor (tests/test_solve_mjx.py,
on trajectories with contacts; :func:`step`'s stages are ``forward_mjx``'s, whose unrolled
factor rounds otherwise);
on a GPU, where MJX's last bits depend on the batch size, an element iterated in the small
batch rounds differently (on an H100, 198 of 65,536 ``maze64_moving`` robots ended elsewhere
after 12,000 steps), and the same command still gives the same bytes
(bench/results/same-bytes-h100-compact.md, chunk-drift-maze64_moving-compact-h100.md: 15.6
against 13.4 M env-steps/s there).

The loop's condition and body are ``mjx.solve``'s (mujoco-mjx 4.1.0, the pinned release;
the test fails if a release changes them).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
from jax.custom_batching import custom_vmap

from . import forward_mjx
from .mjx_import import load_mjx

# unsolved elements a step solves apart, as a fraction of the batch (more: the whole batch)
CAPACITY_FRACTION = 1 / 64


def compacts(model: mujoco.MjModel) -> bool:
    """Whether :func:`step` steps ``model``: its sensor stage off (the simulators' touch
    readings come from ``touch_mjx``), the Newton solver, the implicitfast integrator, the
    pyramidal cone, and contacts its only constraint rows (no equality, friction-loss or
    limit rows: ``_free_start`` follows ``mjx.solve`` for rows that are all contact rows;
    a model with other rows steps with ``mjx.step``)."""
    return bool(model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SENSOR
                and model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
                and model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
                and model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
                and model.opt.iterations > 1
                and model.neq == 0 and model.ntendon == 0 and not model.dof_frictionloss.any()
                and not model.jnt_limited.any())


def _solver():
    load_mjx()
    from mujoco.mjx._src import math, solver
    return math, solver


def _free(d):
    """Whether every constraint row of ``d`` is empty: a zero Jacobian and a zero reference
    acceleration (MJX zeroes both in the rows of a contact that does not penetrate). Such
    rows are never active and add nothing to ``mjx.solve``'s costs, forces or gradient."""
    return ~(jnp.any(d._impl.efc_J != 0) | jnp.any(d._impl.efc_aref != 0))


def _free_start(m, d):
    """``mjx.solve``'s start and loop condition for an element whose rows are all empty
    (``_free``), without its three constraint contexts: the warm start chosen by the Gauss
    cost alone (the rows' cost is +0), the constraint forces zero, the gradient ``M qacc -
    qfrc_smooth``. Returns (what ``_kept`` keeps, whether the loop would run)."""
    math, solver = _solver()
    support = solver.support

    def gauss(qacc):                 # _update_constraint's Gauss cost at ``qacc``, and M qacc
        ma = support.mul_m(m, d, qacc)
        return ma, 0.5 * jnp.dot(ma - d.qfrc_smooth, qacc - d.qacc_smooth)

    qacc = d.qacc_smooth
    if not m.opt.disableflags & solver.DisableBit.WARMSTART:
        qacc = jnp.where(gauss(d.qacc_warmstart)[1] < gauss(d.qacc_smooth)[1], d.qacc_warmstart, d.qacc_smooth)
    grad = gauss(qacc)[0] - d.qfrc_smooth
    # _unsolved with the first context's costs: the improvement is infinite (from cost inf)
    unsolved = ~(math.norm(grad) / _trace_m(m, d) < m.opt.tolerance)
    # the forces: +0 as mjx.solve's contexts give them compiled (XLA turns ``x * active`` into a
    # select), the same values as an eager run's -0; the records and carries compare by value
    return (qacc, jnp.zeros_like(d.qfrc_constraint), jnp.zeros_like(d._impl.efc_force)), unsolved


def _start(m, d):
    """``mjx.solve`` up to its while loop: the warm start and the first context."""
    _, solver = _solver()
    qacc = d.qacc_smooth
    if not m.opt.disableflags & solver.DisableBit.WARMSTART:
        warm = solver.Context.create(m, d.replace(qacc=d.qacc_warmstart), grad=False)
        smth = solver.Context.create(m, d.replace(qacc=d.qacc_smooth), grad=False)
        qacc = jnp.where(warm.cost < smth.cost, d.qacc_warmstart, d.qacc_smooth)
    d = d.replace(qacc=qacc)
    return d, solver.Context.create(m, d)


def _unsolved(m, d, ctx):
    """``mjx.solve``'s loop condition."""
    math, _ = _solver()
    improvement = (ctx.prev_cost - ctx.cost) / _trace_m(m, d)
    gradient = math.norm(ctx.grad) / _trace_m(m, d)
    done = ctx.solver_niter >= m.opt.iterations
    done |= improvement < m.opt.tolerance
    done |= gradient < m.opt.tolerance
    return ~done


def _trace_m(m, d):
    _, solver = _solver()
    return solver._trace_m(m, d)


def _iteration(m, d, ctx):
    """``mjx.solve``'s loop body (the Newton solver's)."""
    _, solver = _solver()
    ctx = solver._linesearch(m, d, ctx)
    ctx = solver._update_constraint(m, d, ctx)
    ctx = solver._update_gradient(m, d, ctx)
    return ctx.replace(search=-ctx.Mgrad, solver_niter=ctx.solver_niter + 1)


def _loop(m, d, ctx):
    return jax.lax.while_loop(lambda c: _unsolved(m, d, c), lambda c: _iteration(m, d, c), ctx)


def _kept(ctx):
    """What ``mjx.solve`` keeps of its context."""
    return ctx.qacc, ctx.qfrc_constraint, ctx.efc_force


def _finish(d, kept):
    qacc, qfrc_constraint, efc_force = kept
    return d.tree_replace({"qfrc_constraint": qfrc_constraint, "qacc": qacc, "_impl.efc_force": efc_force})


@custom_vmap
def solve(m, d):
    """``mjx.solve`` (Newton) of one element; batched, only the unsolved elements iterate."""
    d, ctx = _start(m, d)
    return _finish(d, _kept(_loop(m, d, ctx)))


@solve.def_vmap
def _solve_batch(axis_size, in_batched, m, d):
    m_batched, d_batched = in_batched                      # the model is batched where its geoms move
    m_axes = jax.tree.map(lambda b: 0 if b else None, m_batched)
    d = jax.tree.map(lambda x, b: x if b else jnp.broadcast_to(x, (axis_size,) + x.shape), d, d_batched)
    # an element with empty rows that the loop would leave as it starts is solved here; the
    # others (a penetrating contact, or a gradient left) start and iterate as in mjx.solve
    free_kept, free_unsolved = jax.vmap(_free_start, in_axes=(m_axes, 0))(m, d)
    solving = ~jax.vmap(_free)(d) | free_unsolved
    capacity = max(1, int(axis_size * CAPACITY_FRACTION))
    rank = jnp.cumsum(solving.astype(jnp.int32))          # the running count of elements solved apart

    def solved(m, d):
        d, ctx = jax.vmap(_start, in_axes=(m_axes, 0))(m, d)
        return _kept(jax.vmap(_loop, in_axes=(m_axes, 0, 0))(m, d, ctx))

    def nobody():
        return free_kept

    def everyone():
        return solved(m, d)

    def apart():
        # the k-th element to solve: the first whose running count reaches k + 1
        picked = jnp.minimum(jnp.searchsorted(rank, jnp.arange(1, capacity + 1), side="left"), axis_size - 1)
        m_picked = jax.tree.map(lambda x, b: x[picked] if b else x, m, m_batched)
        kept = solved(m_picked, jax.tree.map(lambda x: x[picked], d))
        slot = jnp.maximum(rank - 1, 0)                    # each solved element's place in ``kept``
        return jax.tree.map(lambda s, c: jnp.where(_column(solving, c), s[slot], c), kept, free_kept)

    kept = jax.lax.switch(branch(rank[-1], capacity), (nobody, apart, everyone))
    out = _finish(d, kept)
    return out, jax.tree.map(lambda _: True, out)


def branch(solving: jax.Array, capacity: int) -> jax.Array:
    """0: no element to solve, 1: at most ``capacity`` (solved apart), 2: more (the whole batch)."""
    return jnp.where(solving == 0, 0, jnp.where(solving > capacity, 2, 1))


def _column(flags, x):
    return flags.reshape(flags.shape + (1,) * (x.ndim - 1))


def step(m, d):
    """``mjx.step`` of a model that :func:`compacts` steps, its solve :func:`solve`, its
    position and acceleration stages and its integrator ``forward_mjx``'s."""
    mjx = load_mjx()
    d = forward_mjx.fwd_position(m, d)
    d = mjx.fwd_velocity(m, d)
    d = mjx.fwd_actuation(m, d)
    d = forward_mjx.fwd_acceleration(m, d)
    if d._impl.efc_J.size == 0:
        d = d.replace(qacc=d.qacc_smooth)
    else:
        d = solve(m, d)
    return forward_mjx.implicit(m, d)
