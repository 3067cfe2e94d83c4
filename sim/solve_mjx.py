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
``mjx.solve``'s computation. Under ``vmap`` (a ``custom_vmap`` rule) every element starts
its solve as ``mjx.solve`` does (warm start, first context); the elements whose loop would
run at least once (``_unsolved``: the loop's own condition) are gathered, at most
``capacity`` of them, their loops run on that small batch, and the results are gathered
back (``searchsorted`` over the running count: gathers, no scatter). More than
``capacity`` unsolved elements in one step run the loop over the whole batch, as MJX
does. Each element goes through the same iterations as in ``mjx.solve``: on the CPU the
step is ``mjx.step``'s to the bit (tests/test_solve_mjx.py, on trajectories with contacts);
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

from .mjx_import import load_mjx

# unsolved elements a step solves apart, as a fraction of the batch (more: the whole batch)
CAPACITY_FRACTION = 1 / 64


def compacts(model: mujoco.MjModel) -> bool:
    """Whether :func:`step` steps ``model``: its sensor stage off (the simulators' touch
    readings come from ``touch_mjx``), the Newton solver, the implicitfast integrator."""
    return bool(model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SENSOR
                and model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
                and model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
                and model.opt.iterations > 1)


def _solver():
    load_mjx()
    from mujoco.mjx._src import math, solver
    return math, solver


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
    m_batched, _ = in_batched                              # the model is batched where its geoms move
    m_axes, d_axes = jax.tree.map(lambda b: 0 if b else None, in_batched)
    d, ctx = jax.vmap(_start, in_axes=(m_axes, d_axes))(m, d)     # every leaf batched from here
    unsolved = jax.vmap(_unsolved, in_axes=(m_axes, 0, 0))(m, d, ctx)
    capacity = max(1, int(axis_size * CAPACITY_FRACTION))
    rank = jnp.cumsum(unsolved.astype(jnp.int32))          # the running count of unsolved elements

    def nobody(ctx):
        return _kept(ctx)

    def everyone(ctx):
        return _kept(jax.vmap(_loop, in_axes=(m_axes, 0, 0))(m, d, ctx))

    def apart(ctx):
        # the k-th unsolved element: the first whose running count reaches k + 1
        picked = jnp.minimum(jnp.searchsorted(rank, jnp.arange(1, capacity + 1), side="left"), axis_size - 1)
        m_picked = jax.tree.map(lambda x, b: x[picked] if b else x, m, m_batched)
        d_picked, ctx_picked = jax.tree.map(lambda x: x[picked], (d, ctx))
        solved = _kept(jax.vmap(_loop, in_axes=(m_axes, 0, 0))(m_picked, d_picked, ctx_picked))
        slot = jnp.maximum(rank - 1, 0)                    # each unsolved element's place in ``solved``
        return jax.tree.map(lambda s, c: jnp.where(_column(unsolved, c), s[slot], c), solved, _kept(ctx))

    kept = jax.lax.switch(branch(rank[-1], capacity), (nobody, apart, everyone), ctx)
    out = _finish(d, kept)
    return out, jax.tree.map(lambda _: True, out)


def branch(unsolved: jax.Array, capacity: int) -> jax.Array:
    """0: no element unsolved, 1: at most ``capacity`` (iterated apart), 2: more (the whole batch)."""
    return jnp.where(unsolved == 0, 0, jnp.where(unsolved > capacity, 2, 1))


def _column(flags, x):
    return flags.reshape(flags.shape + (1,) * (x.ndim - 1))


def step(m, d):
    """``mjx.step`` of a model that :func:`compacts` steps, its solve :func:`solve`."""
    mjx = load_mjx()
    d = mjx.fwd_position(m, d)
    d = mjx.fwd_velocity(m, d)
    d = mjx.fwd_actuation(m, d)
    d = mjx.fwd_acceleration(m, d)
    if d._impl.efc_J.size == 0:
        d = d.replace(qacc=d.qacc_smooth)
    else:
        d = solve(m, d)
    return mjx.implicit(m, d)
