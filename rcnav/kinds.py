"""The strings that select behaviour, as ``Literal`` types with their values in one place.

Annotations use the types; validation, the command line's ``choices`` and error messages use
``values(...)``, so a new kind is added here once.
"""

from __future__ import annotations

from typing import Literal, get_args

ObstacleKind = Literal["blink", "patrol"]       # appears and disappears / shuttles along a segment
Task = Literal["events", "location"]            # event detection (exp. 1-2) / localisation (3-5)
Backend = Literal["c", "mjx"]                   # C MuJoCo on the CPU / MJX batches
BackendChoice = Literal["c", "mjx", "auto"]     # auto: mjx for large batches on a GPU, else c
Readout = Literal["nested", "paper"]            # rcnav's nested-CV selection / the paper's exact one
View = Literal["top", "follow", "both"]         # rendered camera(s); both: side by side
Start = Literal["paper", "random"]              # the world's start pose / a seeded random location and heading


def values(kind) -> tuple[str, ...]:
    """The allowed strings of a ``Literal`` type, in their order."""
    return get_args(kind)


def one_of(kind) -> str:
    """'a', 'b' or 'c': the allowed strings for an error message."""
    names = [repr(v) for v in values(kind)]
    return ", ".join(names[:-1]) + " or " + names[-1] if len(names) > 1 else names[0]
