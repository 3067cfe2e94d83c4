"""``rcnav import``: NumPy (``.npz``) or MATLAB (``.mat``) arrays -> a store ``rcnav train`` reads.

The source holds the reservoir inputs (T, n) and one or both label vectors (T,):
events (0 = none, 1..E) and locations (0..L-1, -1 = unknown). MATLAB column or row
vectors are accepted; ``label_base=1`` shifts 1-based labels (MATLAB's habit) to 0-based.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
from rcnav.errors import RcnavError


class ImportError_(RcnavError, ValueError):
    """Bad source data; the message names the file, the key and the value."""


def read_arrays(source: str | Path) -> dict[str, np.ndarray]:
    source = Path(source)
    if not source.exists():
        raise ImportError_(f"source {str(source)!r}: not found")
    suffix = source.suffix.lower()
    try:
        if suffix == ".npz":
            with np.load(source, allow_pickle=False) as f:
                return {k: f[k] for k in f.files}
        if suffix == ".mat":
            from scipy.io import loadmat
            return {k: v for k, v in loadmat(source).items() if not k.startswith("__")}
    except (OSError, ValueError, NotImplementedError, zipfile.BadZipFile, EOFError) as exc:
        raise ImportError_(f"source {str(source)!r}: cannot be read ({exc})") from None
    raise ImportError_(f"source {str(source)!r}: must be a .npz (NumPy) or .mat (MATLAB) file")


def _vector(source, key: str, data: np.ndarray, n: int) -> np.ndarray:
    v = np.asarray(data)
    if v.ndim == 2 and 1 in v.shape:
        v = v.ravel()
    if v.ndim != 1 or len(v) != n:
        raise ImportError_(f"source {str(source)!r}: {key!r} has shape {np.shape(data)}; expected ({n},) "
                           "like the inputs")
    if v.dtype.kind == "f":
        if not np.all(np.isfinite(v)) or np.any(v != np.round(v)):
            i = int(np.argmax(~np.isfinite(v) | (v != np.round(v))))
            raise ImportError_(f"source {str(source)!r}: {key}[{i}] = {v[i].item()!r}: labels must be integers")
    elif v.dtype.kind not in "iub":
        raise ImportError_(f"source {str(source)!r}: {key!r} has dtype {v.dtype}; labels must be integers")
    return v.astype(np.int64)


def import_arrays(source: str | Path, out: str | Path, *, inputs_key: str = "inputs",
                  event_key: str | None = "event", location_key: str | None = "location",
                  label_base: int = 0, overwrite: bool = False) -> Path:
    from rcnav.sim.store import write_label_store

    arrays = read_arrays(source)
    if inputs_key not in arrays:
        raise ImportError_(f"source {str(source)!r}: has no array {inputs_key!r} (has: "
                           f"{', '.join(sorted(arrays)) or 'none'})")
    inputs = np.asarray(arrays[inputs_key])
    if inputs.ndim != 2 or inputs.shape[0] < 2 or inputs.dtype.kind not in "fiu":
        raise ImportError_(f"source {str(source)!r}: {inputs_key!r} has shape {inputs.shape} and dtype "
                           f"{inputs.dtype}; expected numbers of shape (T, n_inputs)")
    if not np.all(np.isfinite(inputs)):
        i, j = np.argwhere(~np.isfinite(inputs))[0]
        raise ImportError_(f"source {str(source)!r}: {inputs_key}[{i}, {j}] = {inputs[i, j].item()!r}: not finite")
    if label_base not in (0, 1):
        raise ImportError_(f"label_base = {label_base!r}: must be 0 or 1")
    labels, attrs = {}, {"source": str(source), "imported": True}
    for name, key, low in (("event", event_key, 0), ("location", location_key, -1)):
        if key is None or key not in arrays:
            continue
        v = _vector(source, key, arrays[key], len(inputs)) - label_base
        if v.min() < low:
            i = int(np.argmin(v))
            raise ImportError_(f"source {str(source)!r}: {key}[{i}] = {v[i] + label_base}: below "
                               f"{low + label_base} (label_base {label_base})")
        labels[name] = v
        attrs["n_events" if name == "event" else "n_locations"] = int(v.max()) + (0 if name == "event" else 1)
    if not labels:
        raise ImportError_(f"source {str(source)!r}: has neither {event_key!r} nor {location_key!r} labels")
    return write_label_store(out, inputs, labels, attrs, overwrite=overwrite)
