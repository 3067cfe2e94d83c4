"""The carry of a rollout after a chunk, one format for both backends: what a resumed run
needs to continue bit-identically.

Named host arrays: ``data_<field>`` for the physics state fields a step reads
(``CARRY_FIELDS`` of ``MjData`` / ``mjx.Data``; the controls are set anew every step) and
``agent_<field>`` for the agent state. The noise needs none: it is a function of the seed
and the block index.
"""

from __future__ import annotations

import numpy as np

from rcnav.errors import RcnavError

from . import agent as A

CARRY_FIELDS = ("qpos", "qvel", "act", "mocap_pos", "mocap_quat", "qacc_warmstart", "sensordata", "time")


class CarryError(RcnavError, ValueError):
    """A saved carry that this version cannot continue from."""


def to_carry(physics: dict, state: A.AgentState) -> dict:
    """Named host arrays of one rollout's physics fields and agent state."""
    out = {f"data_{k}": np.array(physics[k]) for k in CARRY_FIELDS}
    out.update({f"agent_{k}": np.array(v) for k, v in state._asdict().items()})
    return out


def from_carry(carry: dict) -> tuple[dict, A.AgentState]:
    """The inverse of :func:`to_carry` (physics fields by name, agent state)."""
    missing = [f"data_{k}" for k in CARRY_FIELDS if f"data_{k}" not in carry]
    missing += [f"agent_{k}" for k in A.AgentState._fields if f"agent_{k}" not in carry]
    if missing:
        raise CarryError(f"carry: field {missing[0]!r} is missing (written by another rcnav version?); "
                         "the store cannot be resumed: regenerate it with --overwrite")
    return ({k: carry[f"data_{k}"] for k in CARRY_FIELDS},
            A.AgentState(**{k: carry[f"agent_{k}"] for k in A.AgentState._fields}))
