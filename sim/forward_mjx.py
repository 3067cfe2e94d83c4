"""The MJX stages of the simulators' step that call device libraries for tiny problems.

A step of ``mjx.step`` factors the robot's 3x3 inertia twice (``smooth.factor_m`` and
``forward.implicit``, each a ``cho_factor``) and solves with the factors twice (``solve_m``
in ``fwd_acceleration``, ``cho_solve`` in ``implicit``). Vmapped over a batch on a GPU each
is a batched cuSOLVER or cuBLAS call: 2 potrf and 4 trsm calls (8 launches) per step, 5.4
of maze64's 35.4 ns of device time per env-step on an H200
(bench/results/kernel-profile-maze64-h200.md), and its collision's cull is a sort (2.1 ns,
``collision_mjx``).

Here the factorisation and the two triangular solves of a dense inertia of at most
``UNROLLED_DOFS`` dofs are written out element by element (:func:`cholesky`,
:func:`cho_solve`): XLA fuses them with the arithmetic around them. The factors are those of
``jax.scipy.linalg.cho_factor`` (upper, ``lower=False``) up to float32 rounding, but not to
the bit (the libraries sum in their own order), so with ``SMALL_FACTOR`` on the step is
``mjx.step`` within rounding (tests/test_forward_mjx.py: one step of 256 robots;
tests/test_solve_mjx.py: rollouts through contacts) and C MuJoCo's within the stated
tolerances (tests/test_mjx_equals_c.py); with it off, :func:`fwd_position`,
:func:`fwd_acceleration` and :func:`implicit` are MJX's (mujoco-mjx 4.1.0, the pinned release)
to the bit, collision included. The same command still gives the same bytes: nothing here
depends on the batch or the device's scheduling.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .collision_mjx import collision
from .mjx_import import load_mjx

# the step factors a dense inertia of at most this many dofs element by element (the robot: 3)
UNROLLED_DOFS = 6
SMALL_FACTOR = True


def cholesky(a: jax.Array) -> jax.Array:
    """The upper factor U (U^T U = a) of a small symmetric positive definite ``a`` (n, n), as
    ``jax.scipy.linalg.cho_factor(a)[0]`` (zeros below the diagonal; NaN where not definite)."""
    n = a.shape[-1]
    u = [[jnp.zeros_like(a[..., 0, 0]) for _ in range(n)] for _ in range(n)]
    for j in range(n):
        s = a[..., j, j]
        for k in range(j):
            s = s - u[k][j] * u[k][j]
        u[j][j] = jnp.sqrt(s)
        for i in range(j + 1, n):
            s = a[..., j, i]
            for k in range(j):
                s = s - u[k][j] * u[k][i]
            u[j][i] = s / u[j][j]
    return jnp.stack([jnp.stack(row, axis=-1) for row in u], axis=-2)


def cho_solve(u: jax.Array, b: jax.Array) -> jax.Array:
    """x (n,) with U^T U x = b, for the upper factor ``u`` of :func:`cholesky`."""
    n = u.shape[-1]
    y = []
    for i in range(n):                     # U^T y = b
        s = b[..., i]
        for k in range(i):
            s = s - u[..., k, i] * y[k]
        y.append(s / u[..., i, i])
    x = [None] * n
    for i in reversed(range(n)):           # U x = y
        s = y[i]
        for k in range(i + 1, n):
            s = s - u[..., i, k] * x[k]
        x[i] = s / u[..., i, i]
    return jnp.stack(x, axis=-1)


def _unrolled(m) -> bool:
    load_mjx()
    from mujoco.mjx._src import support
    return SMALL_FACTOR and not support.is_sparse(m) and m.nv <= UNROLLED_DOFS


def factor_m(m, d):
    """``smooth.factor_m``: the inertia's factor, unrolled for a small dense one."""
    load_mjx()
    from mujoco.mjx._src import smooth
    if not _unrolled(m):
        return smooth.factor_m(m, d)
    return d.tree_replace({"_impl.qLD": cholesky(d._impl.M)})


def solve_m(m, d, x):
    """``smooth.solve_m``: x solved with the inertia's factor."""
    load_mjx()
    from mujoco.mjx._src import smooth
    if not _unrolled(m):
        return smooth.solve_m(m, d, x)
    return cho_solve(d._impl.qLD, x)


def fwd_position(m, d):
    """``mjx.fwd_position`` with :func:`factor_m` and ``collision_mjx.collision``."""
    load_mjx()
    from mujoco.mjx._src import constraint, smooth

    d = smooth.kinematics(m, d)
    d = smooth.com_pos(m, d)
    d = smooth.camlight(m, d)
    d = smooth.tendon(m, d)
    d = smooth.crb(m, d)
    d = smooth.tendon_armature(m, d)
    d = factor_m(m, d)
    d = collision(m, d)
    d = constraint.make_constraint(m, d)
    return smooth.transmission(m, d)


def fwd_acceleration(m, d):
    """``mjx.fwd_acceleration`` with :func:`solve_m`."""
    load_mjx()
    from mujoco.mjx._src import support

    qfrc_applied = d.qfrc_applied + support.xfrc_accumulate(m, d)
    qfrc_smooth = d.qfrc_passive - d.qfrc_bias + d.qfrc_actuator + qfrc_applied
    return d.replace(qfrc_smooth=qfrc_smooth, qacc_smooth=solve_m(m, d, qfrc_smooth))


def implicit(m, d):
    """``mjx.implicit`` (the implicitfast integrator), its factor and solve unrolled for a
    small dense inertia."""
    load_mjx()
    from mujoco.mjx._src import derivative, forward

    if not _unrolled(m):
        return forward.implicit(m, d)
    qderiv = derivative.deriv_smooth_vel(m, d)
    qacc = d.qacc
    if qderiv is not None:
        qm = d._impl.M - m.opt.timestep * qderiv
        qacc = cho_solve(cholesky(qm), d.qfrc_smooth + d.qfrc_constraint)
    return forward._advance(m, d, d.act_dot, qacc)
