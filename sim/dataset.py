"""Reading rollout stores back: numpy arrays or an ``xarray.Dataset``."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import zarr

from .check import missing_chunks
from .store import ARRAYS, StoreError, read_marker


@dataclasses.dataclass
class Dataset:
    """The committed part of one group (``resampled`` or ``full``) of a store."""
    path: Path
    group: str
    attrs: dict
    arrays: dict[str, np.ndarray]
    complete: bool

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    def __len__(self) -> int:
        return len(next(iter(self.arrays.values())))

    def to_xarray(self):
        """The same data as an ``xarray.Dataset`` with named dimensions."""
        import xarray as xr

        data = {}
        for name, values in self.arrays.items():
            dims = ("time",) + ARRAYS[name][2]
            data[name] = (dims, values)
        return xr.Dataset(data, attrs={"rcnav": self.attrs})


def open_dataset(path: str | Path, group: str = "resampled", allow_partial: bool = False) -> Dataset:
    """Opens a store written by :class:`sim.store.StoreWriter`.

    Args:
      path: the store folder.
      group: ``"resampled"`` or ``"full"``.
      allow_partial: return the committed part of a store that is not complete
        (otherwise an incomplete store is an error).

    Raises:
      StoreError: missing, not an rcnav store, incomplete, a chunk file missing, or a chunk
        that fails its checksum.
    """
    path = Path(path)
    if not path.exists():
        raise StoreError(f"store {str(path)!r}: not found")
    marker = read_marker(path)
    if not marker.get("complete") and not allow_partial:
        raise StoreError(f"store {str(path)!r}: incomplete ({marker.get('committed_steps')} of "
                         f"{marker.get('steps')} steps committed); finish or regenerate it")
    try:
        root = zarr.open_group(zarr.storage.LocalStore(path, read_only=True), mode="r")
    except Exception as exc:  # zarr raises several types for a broken store
        raise StoreError(f"store {str(path)!r}: cannot be opened as Zarr ({exc})") from None
    attrs = dict(root.attrs.get("rcnav", {}))
    if group not in ("resampled", "full"):
        raise StoreError(f"group = {group!r}: must be 'resampled' or 'full'")
    if group not in root:
        raise StoreError(f"store {str(path)!r}: has no {group!r} group (full-rate data was not stored)")
    factor = int(attrs.get("resample_factor", 1)) if group == "resampled" else 1
    n = int(marker["committed_steps"]) // factor
    arrays = {}
    for name in ARRAYS:
        key = f"{group}/{name}"
        try:
            array = root[key] if key in root else None
        except Exception as exc:
            raise StoreError(f"store {str(path)!r}: array {key} has unreadable metadata ({type(exc).__name__}: "
                             f"{exc}); the store is corrupt") from None
        if array is None:
            continue
        missing = missing_chunks(array, n) if attrs.get("schema_version", 1) >= 2 else []
        if missing:
            raise StoreError(f"store {str(path)!r}: array {key} has no file for chunk {missing[0]} of its "
                             "committed rows; the store is corrupt (rcnav check lists every fault)")
        try:
            arrays[name] = array[:n]
        except Exception as exc:
            raise StoreError(f"store {str(path)!r}: array {key} cannot be read ({type(exc).__name__}: "
                             f"{exc}); the store is corrupt") from None
    if "pose" not in arrays and "inputs" not in arrays:
        raise StoreError(f"store {str(path)!r}: group {group!r} has neither 'pose' nor 'inputs'")
    if group == "full" and "inputs" not in arrays:
        from .schema import reservoir_inputs
        arrays = {"inputs": reservoir_inputs(np, arrays), **arrays}
    return Dataset(path, group, attrs, arrays, bool(marker.get("complete")))


class WorldChangedWarning(UserWarning):
    """A store's world file (or shipped world) differs from the copy the store was written with."""


def store_world(data: Dataset):
    """The world a store was written with, rebuilt from its own attrs (``mjcf.WorldSpec``).

    When the world its config names (a shipped name or a file path) still loads but differs,
    a :class:`WorldChangedWarning` names the store, the world and the first differing field;
    the store's own copy is returned either way, so that a moved or edited world file never
    draws or labels the wrong world.
    """
    import dataclasses
    import json
    import warnings

    from rcnav.mjcf import load_world
    from rcnav.mjcf.spec import SpecError, spec_from_dict

    saved = data.attrs.get("world")
    if not isinstance(saved, dict):
        raise KeyError(f"store {str(data.path)!r}: its attrs hold no world (an imported store?)")
    spec = spec_from_dict(saved)
    named = data.attrs.get("config", {}).get("world")
    if named:
        try:
            now = json.loads(json.dumps(dataclasses.asdict(load_world(named))))
        except (SpecError, OSError):
            now = None              # moved or broken: the store's copy is what there is
        if now is not None and now != saved:
            field = sorted(k for k in set(saved) | set(now) if now.get(k) != saved.get(k))[0]
            warnings.warn(f"store {str(data.path)!r}: world {named!r} has changed since the store was written "
                          f"(field {field!r} differs); using the store's own copy", WorldChangedWarning,
                          stacklevel=2)
    return spec
