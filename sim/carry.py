"""The carry of a rollout after a chunk, one format for both backends: what a resumed run
needs to continue bit-identically; and the chunk a batch rollout of either backend yields.

Named host arrays: ``data_<field>`` for the physics state fields a step reads
(``CARRY_FIELDS`` of ``MjData`` / ``mjx.Data``; the controls are set anew every step) and
``agent_<field>`` for the agent state. The noise needs none: it is a function of the seed
and the block index.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rcnav.errors import RcnavError

from . import agent as A

CARRY_FIELDS = ("qpos", "qvel", "act", "mocap_pos", "mocap_quat", "qacc_warmstart", "sensordata", "time")


class BatchChunk(NamedTuple):
    """One chunk of a batch of rollouts (``backend_mjx.rollout_mjx``, ``backend_c.rollout_c_batch``)."""
    index: int
    full: dict | None     # (B, T, ...) host arrays, when full-rate data is kept
    resampled: dict       # (B, T / factor, ...) host arrays
    resets: np.ndarray    # (B, T) bool: the physics guard reset the element at that step
    carry: list           # per element: the carry after this chunk, as named host arrays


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
