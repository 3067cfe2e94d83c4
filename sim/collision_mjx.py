"""MJX's collision with its culls as passes over the values instead of sorts.

``mjx.collision`` keeps, per group of geom pairs, the ``max_geom_pairs`` pairs whose bounding
spheres are nearest (``jax.lax.top_k`` of minus their gap) and then the
``max_contact_points`` deepest contacts. On a GPU each ``top_k`` is a sort kernel over the
batch: in ``maze64`` (a robot against 40 boxes, 4 pairs kept) the broad phase's sort took
2.1 of 35.4 ns of device time per env-step on an H200
(bench/results/kernel-profile-maze64-h200.md), for picking 4 of 40 values.

:func:`smallest` picks the same indices as ``top_k(-values, k)`` without a sort, in k
passes: the largest value not yet taken in ``top_k``'s order (IEEE total order of the
floats, as integer keys), and of equal ones the lowest index. It selects and computes
nothing else, so :func:`collision` gives ``mjx.collision``'s contacts to the bit on
any device (tests/test_collision_mjx.py against ``top_k`` with ties, signed zeros and NaNs;
tests/test_forward_mjx.py: MJX's position stage to the bit). ``forward_mjx`` steps with it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .mjx_import import load_mjx

# :func:`smallest` picks by passes up to this many values (k; MJX's culls here keep 4)
MAX_PASSES = 16


def _total_order_key(values: jax.Array) -> jax.Array:
    """Integer keys (of the floats' width) ordered as IEEE total order orders ``values``
    (-NaN < -inf < ... < -0 < +0 < ... < +inf < NaN), the order of ``top_k``'s comparisons."""
    signed = jnp.int64 if values.dtype == jnp.float64 else jnp.int32
    bits = jax.lax.bitcast_convert_type(values, signed)
    magnitude = jnp.array(jnp.iinfo(signed).max, signed)
    return bits ^ ((bits >> (jnp.iinfo(signed).bits - 1)) & magnitude)


def smallest(values: jax.Array, k: int) -> jax.Array:
    """(k,) indices of ``values`` (n,) as ``jax.lax.top_k(-values, k)[1]`` gives them: the
    largest of ``-values`` first, equal ones by index. k passes over the values (``top_k``
    itself for k > ``MAX_PASSES``)."""
    if k > MAX_PASSES:
        return jax.lax.top_k(-values, k)[1]
    key = _total_order_key(-values)
    lowest = jnp.array(jnp.iinfo(key.dtype).min, key.dtype)
    index = jnp.arange(values.shape[0])
    taken = jnp.zeros(values.shape, bool)
    picked = []
    for _ in range(k):
        best = jnp.max(jnp.where(taken, lowest, key))          # the largest key not yet taken
        first = jnp.argmax((key == best) & ~taken)              # its lowest index
        picked.append(first)
        taken = taken | (index == first)
    return jnp.stack(picked).astype(jnp.int32)


def collision(m, d):
    """``mjx.collision`` (mujoco-mjx 4.1.0) with its two ``top_k`` culls as :func:`smallest`."""
    load_mjx()
    from mujoco.mjx._src import collision_driver as cd

    if not isinstance(m._impl, cd.ModelJAX) or not isinstance(d._impl, cd.DataJAX):
        raise ValueError("collision requires JAX backend implementation.")
    if d._impl.ncon == 0:
        return d
    max_geom_pairs = cd._numeric(m, "max_geom_pairs")
    max_contact_points = cd._numeric(m, "max_contact_points")

    groups = cd._contact_groups(m, d)
    for key, contact in groups.items():
        if (max_geom_pairs > -1 and contact.geom.shape[0] > max_geom_pairs
                and not set(key.types) & cd._GEOM_NO_BROADPHASE):
            pos1, pos2 = d.geom_xpos[contact.geom.T]
            size1, size2 = m.geom_rbound[contact.geom.T]
            dist = jax.vmap(jnp.linalg.norm)(pos2 - pos1) - (size1 + size2)
            idx = smallest(dist, max_geom_pairs)
            contact = jax.tree_util.tree_map(lambda x, idx=idx: x[idx], contact)
        func = cd._COLLISION_FUNC[key.types]
        dist, pos, frame = func(m, d, key, contact.geom)
        if func.ncon > 1:
            contact = jax.tree_util.tree_map(lambda x, r=func.ncon: jnp.repeat(x, r, axis=0), contact)
        groups[key] = contact.replace(dist=dist, pos=pos, frame=frame)

    condim_groups = {}
    for key, contact in groups.items():
        condim_groups.setdefault(key.condim, []).append(contact)
    if max_contact_points > -1:
        for key, contacts in condim_groups.items():
            contact = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *contacts)
            if contact.geom.shape[0] > max_contact_points:
                idx = smallest(contact.dist, max_contact_points)
                contact = jax.tree_util.tree_map(lambda x, idx=idx: x[idx], contact)
            condim_groups[key] = [contact]

    contacts = sum([condim_groups[k] for k in sorted(condim_groups)], [])
    contact = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *contacts)
    return d.tree_replace({"_impl.contact": contact})
