"""Imports ``mujoco.mjx`` lazily: once its version is checked against MuJoCo's, and with
the "Failed to import warp" lines it prints hidden.

mujoco and mujoco-mjx are released together (both 4.1.0, say) and an MJX of one release
reads fields of ``MjModel`` that another release may not have: mujoco 4.1.0 with
mujoco-mjx 3.17.0 fails inside ``mjx.put_model`` (``MjModel`` has no ``geom_solmix``).
So before MJX is imported, the installed pair is compared, and a mismatch is one clear
error (``MjxVersionError``) naming both versions and the fix.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import io
import os
import sys
from rcnav.errors import RcnavError


class MjxVersionError(RcnavError, RuntimeError):
    """The installed mujoco and mujoco-mjx are not of one release."""


def release(version: str) -> tuple[int, int]:
    """The release line (major, minor) of a version string such as ``4.1.0`` or ``4.1.0.dev3``."""
    parts = version.split(".")
    try:
        return int(parts[0]), int(parts[1])
    except (IndexError, ValueError):
        raise MjxVersionError(f"cannot read the version {version!r}") from None


def check_pair(mujoco_version: str, mjx_version: str) -> None:
    """Raises ``MjxVersionError`` unless the two versions are of one release line (x.y)."""
    if release(mujoco_version) != release(mjx_version):
        line = ".".join(map(str, release(mujoco_version)))
        raise MjxVersionError(
            f"mujoco {mujoco_version} and mujoco-mjx {mjx_version} are not of one release, and MJX "
            f"fails with them: install the pair together, e.g. pip install 'mujoco-mjx=={line}.*' "
            f"'mujoco=={line}.*' (or ./run.sh, which installs the tested pair from requirements/)")


def installed_pair() -> tuple[str, str]:
    """(mujoco's version, mujoco-mjx's version) as installed. MuJoCo's is the compiled
    library's own (``mujoco.__version__``: mujoco-core's, under the ``mujoco`` meta-package)."""
    import mujoco
    try:
        mjx_version = importlib.metadata.version("mujoco-mjx")
    except importlib.metadata.PackageNotFoundError:
        raise MjxVersionError(
            f"the MJX backend needs mujoco-mjx {mujoco.__version__} (the release of the installed "
            f"mujoco), and it is not installed: pip install 'mujoco-mjx=={mujoco.__version__}'") from None
    return mujoco.__version__, mjx_version


def load_mjx():
    """Returns the ``mujoco.mjx`` module, after checking the installed pair; anything it
    prints while importing is dropped.

    Raises:
        MjxVersionError: mujoco and mujoco-mjx of different releases, or no mujoco-mjx.
    """
    if "mujoco.mjx" in sys.modules:
        return sys.modules["mujoco.mjx"]
    check_pair(*installed_pair())
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull, contextlib.redirect_stdout(io.StringIO()):
            os.dup2(devnull.fileno(), 1)
            from mujoco import mjx
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return mjx
