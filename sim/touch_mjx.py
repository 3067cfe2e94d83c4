"""The robot's touch readings in MJX from a step's contacts, without MJX's sensor pass.

MuJoCo's touch sensor (engine_sensor.c; MJX's ``sensor.py`` computes it the same way) sums
the normal force of every contact of the site's body whose normal ray, from the contact
point, passes through the site's volume. MJX's sensor pass decodes each contact's force
with small scatters and writes ``sensordata`` with another: on a GPU, in their
deterministic form. With the whole stage off a maze64 step took 14 of its 54.6 ns less on
an H100 (bench/results/step-parts-maze64-h100-levers.md); these sums' own cost there is
not measured yet. Here the same sums are gathers and one product, run
after ``mjx.step`` on the contacts, constraint forces and site poses that step computed
(the values the sensor pass reads inside the step), with the sensor stage disabled in
the stepped model (``backend_mjx.mjx_model``). Checked against MJX's own sensor output
(tests/test_mjx_movers.py) and C MuJoCo's (tests/test_mjx_equals_c.py).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from .mjx_import import load_mjx


def reads_touch_only(model: mujoco.MjModel) -> bool:
    """Whether ``touch_readings`` gives every sensor of ``model`` as MJX's sensor pass would:
    touch sensors only (the simulators' models), without cutoff or noise, pyramidal cones."""
    touch = model.sensor_type == mujoco.mjtSensor.mjSENS_TOUCH
    return bool(model.nsensor and touch.all() and not model.sensor_cutoff.any() and not model.sensor_noise.any()
                and model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL)


class TouchSites(NamedTuple):
    """The touch sensors' sites and the constraint rows of each contact's normal force
    (static: MJX's contacts and their rows are fixed by the model)."""
    site: np.ndarray        # (S,) site id of each touch sensor, in sensor order
    body: np.ndarray        # (S,) the sites' bodies
    size: np.ndarray        # (S, 3) the sites' sizes
    site_type: int          # their one site type (mjtGeom)
    geom_body: np.ndarray   # (ngeom,) body of each geom
    rows: np.ndarray        # (C, R) efc rows whose sum is each contact's normal force
    row_used: np.ndarray    # (C, R) which of them belong to the contact
    valid: np.ndarray       # (C,) contacts with constraint rows

    @classmethod
    def build(cls, model: mujoco.MjModel, touch_adr: np.ndarray) -> TouchSites:
        if not reads_touch_only(model):
            raise ValueError("touch readings: the model has sensors other than touch sensors, a cutoff, "
                             "noise or an elliptic cone (keep MJX's sensor pass)")
        touch = np.flatnonzero(model.sensor_type == mujoco.mjtSensor.mjSENS_TOUCH)
        if not np.array_equal(model.sensor_adr[touch], touch_adr):
            raise ValueError(f"touch readings: the touch sensors' addresses {model.sensor_adr[touch].tolist()} "
                             f"are not the robot's {np.asarray(touch_adr).tolist()}")
        site = model.sensor_objid[touch]
        if np.any(model.site_type[site] != model.site_type[site[0]]):
            raise ValueError("touch readings: the touch sites must share one site type")
        contact = load_mjx().make_data(model)._impl.contact
        # a pyramidal contact of dimension d has 2 (d - 1) rows (1 when frictionless); the
        # normal force is their sum (MJX: support._decode_pyramid)
        width = np.where(contact.dim == 1, 1, 2 * (contact.dim - 1))
        span = np.arange(int(width.max(initial=1)))
        rows = np.maximum(contact.efc_address, 0)[:, None] + span[None]
        return cls(site.astype(np.int32), model.site_bodyid[site].astype(np.int32), model.site_size[site].copy(),
                   int(model.site_type[site[0]]), model.geom_bodyid.astype(np.int32), rows.astype(np.int32),
                   span[None] < width[:, None], contact.efc_address >= 0)


def touch_readings(sites: TouchSites, d) -> jax.Array:
    """(S,) touch values of one robot's ``mjx.Data`` after ``mjx.step``, as MuJoCo's touch
    sensors give them (the op order of MJX's ``sensor_acc``)."""
    mjx = load_mjx()
    contact = d._impl.contact
    pyramid = d._impl.efc_force[sites.rows]                                                  # (C, R)
    if not sites.row_used.all():      # contacts of several dimensions: each sums its own rows
        pyramid = jnp.where(sites.row_used, pyramid, 0.0)
    force = jnp.sum(pyramid, axis=-1)                                                         # (C,)
    force = jnp.where(sites.valid, force, 0.0)
    conbody = jnp.asarray(sites.geom_body)[contact.geom]                                     # (C, 2)
    conbody0 = sites.body[:, None] == conbody[None, :, 0]                                      # (S, C)
    conbody1 = sites.body[:, None] == conbody[None, :, 1]
    touching = sites.valid[None] & (conbody0 | conbody1)
    conray = jax.vmap(lambda frame, f: mjx._src.math.normalize(frame[0] * f))(contact.frame, force)   # (C, 3)
    conray = jnp.where(conbody1[..., None], -conray, conray)                                   # (S, C, 3)

    def distance(size, xpos, xmat, rays):
        pnt = jnp.sum((contact.pos - xpos)[..., :, None] * xmat, axis=-2)
        vec = jnp.sum(rays[..., :, None] * xmat, axis=-2)
        return jax.vmap(lambda p, v: mjx._src.ray.ray_geom(size, p, v, sites.site_type))(pnt, vec)

    dist = jax.vmap(distance)(jnp.asarray(sites.size, d.site_xpos.dtype), d.site_xpos[sites.site],
                              d.site_xmat[sites.site], conray)                                 # (S, C)
    dist = jnp.where(jnp.isinf(dist), 0, dist)
    return jnp.dot((dist > 0) & touching, force)
