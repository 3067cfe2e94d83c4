"""The base of every error rcnav raises for bad input or a failed run.

``except rcnav.RcnavError`` catches them all; each subclass also derives from the
built-in exception it refines (``ValueError`` for a bad value, ``RuntimeError`` for a
failed run), so code written against those keeps working. This module imports nothing,
so every part of rcnav (the reservoir too, which knows no robot) can derive from it.
"""


class RcnavError(Exception):
    """Base of rcnav's own exceptions."""
