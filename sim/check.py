"""Verifying a dataset store (``rcnav check``): everything a reader relies on, each fault named.

Checked, in order: the commit marker; the Zarr metadata and the ``rcnav`` attrs; that
the store is complete (every step committed, no carry file left); per group, that every
array the layout names is there with its dtype, its length (the committed samples) and
its trailing dimensions; per chunk, that the chunk file exists (Zarr reads a missing
chunk silently as its fill value) and decodes (zstd, then the crc32c checksum); per
array, that its values are finite and in their range (labels within the world's
locations and events, readings in [0, 1]).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import zarr

from .schema import FIXED_DIMS, SCHEMA, dims
from .store import ARRAYS, CARRY, SCHEMA_VERSION, StoreError, read_marker

# the values these arrays may hold (inclusive), beyond being finite; labels: by the world
RANGES = {name: f.bounds for name, f in SCHEMA.items() if isinstance(f.bounds, tuple)}
LABELS = tuple(name for name, f in SCHEMA.items() if f.bounds == "label")


@dataclasses.dataclass
class CheckReport:
    path: Path
    problems: list[str]
    summary: str           # what was verified, for a store with no problems

    @property
    def ok(self) -> bool:
        return not self.problems


def missing_chunks(array: zarr.Array, rows: int) -> list[int]:
    """Indices (along time) of the chunks covering the first ``rows`` rows that have no file
    (none for an array with an empty dimension: a world without obstacles has no chunks)."""
    if 0 in array.shape:
        return []
    root = Path(str(array.store_path.store.root)) / array.path
    step = array.chunks[0]
    rest = (0,) * (array.ndim - 1)
    return [k for k in range(-(-rows // step))
            if not (root / array.metadata.encode_chunk_key((k,) + rest)).is_file()]


def check_store(path: str | Path) -> CheckReport:
    """Every problem of the store at ``path`` (an empty list: it is sound)."""
    path = Path(path)
    problems: list[str] = []
    if not path.is_dir():
        return CheckReport(path, [f"{str(path)!r} is not a store folder" if path.exists()
                                  else f"{str(path)!r} not found"], "")
    try:
        marker = read_marker(path)
    except StoreError as exc:
        return CheckReport(path, [str(exc)], "")
    try:
        root = zarr.open_group(zarr.storage.LocalStore(path, read_only=True), mode="r")
        attrs = json.loads(json.dumps(dict(root.attrs).get("rcnav", {})))
    except Exception as exc:       # zarr raises several types for broken metadata
        return CheckReport(path, [f"metadata cannot be read as Zarr v3 ({type(exc).__name__}: {exc})"], "")
    for key in ("schema_version", "steps", "resample_factor", "chunk_steps"):
        if not isinstance(attrs.get(key), int):
            problems.append(f"attrs['rcnav'][{key!r}] = {attrs.get(key)!r}: missing or not an integer")
    if problems:
        return CheckReport(path, problems, "")
    if attrs["schema_version"] not in (1, SCHEMA_VERSION):
        problems.append(f"schema_version = {attrs['schema_version']}: this rcnav reads 1 and {SCHEMA_VERSION}")
    steps, factor = attrs["steps"], attrs["resample_factor"]
    committed = marker.get("committed_steps")
    if not isinstance(committed, int) or not 0 <= committed <= steps:
        return CheckReport(path, problems + [f"commit marker: committed_steps = {committed!r}, "
                                             f"must be in [0, {steps}]"], "")
    if not marker.get("complete"):
        problems.append(f"incomplete: {committed} of {steps} steps committed (resume it with the command "
                        "that wrote it)")
    elif committed != steps:
        problems.append(f"marked complete with {committed} of {steps} steps committed")
    elif list(path.glob(CARRY.replace("{:06d}", "*"))):
        problems.append("marked complete but resume carry files are left")

    rollout = "world" in attrs           # a simulator's store; otherwise imported (inputs and labels)
    if rollout:
        problems += _world_problems(attrs["world"])
    groups = {"resampled": committed // factor}
    if attrs.get("full_rate"):
        groups["full"] = committed
    chunks_read = 0
    for group, rows in groups.items():
        if group not in root:
            problems.append(f"group {group!r} is missing")
            continue
        wanted = [n for n, (full, res, _) in ARRAYS.items() if (res if group == "resampled" else full)]
        if not rollout:
            wanted = ["inputs"]
            if not any(f"{group}/{n}" in root for n in LABELS):
                problems.append(f"{group}: has neither 'event' nor 'location' labels")
        for name in ARRAYS:
            key = f"{group}/{name}"
            try:
                array = root[key] if key in root else None
            except Exception as exc:       # its zarr.json is damaged
                problems.append(f"{key}: metadata cannot be read ({type(exc).__name__}: {exc})")
                continue
            if array is None:
                if name in wanted:
                    problems.append(f"{key} is missing")
                continue
            problems += _check_array(array, key, name, group, rows, attrs, rollout,
                                     chunk_files=attrs["schema_version"] >= 2)
            chunks_read += 0 if 0 in array.shape else -(-rows // array.chunks[0])
    summary = (f"{committed} steps, {', '.join(f'{g} {n} rows' for g, n in groups.items())}; "
               f"{chunks_read} chunks decoded and checksummed")
    return CheckReport(path, problems, summary)


def _world_problems(saved) -> list[str]:
    """The store's own world: every location point and target its robot can reach (a class the
    robot can never visit makes a dataset whose labels cannot cover the world)."""
    from rcnav.mjcf.spec import unreachable, spec_from_dict

    try:
        spec = spec_from_dict(saved)
        problems = unreachable(spec)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:   # a damaged copy
        return [f"attrs['rcnav']['world'] cannot be read as a world ({type(exc).__name__}: {exc})"]
    return [f"world {spec.name!r}: field {field!r} = {value!r}: {why}" for field, value, why in problems]


def _check_array(array, key: str, name: str, group: str, rows: int, attrs: dict, rollout: bool,
                 chunk_files: bool) -> list[str]:
    problems = []
    dtype = ARRAYS[name][0 if group == "full" else 1]
    if str(array.dtype) != dtype:
        problems.append(f"{key}: dtype {array.dtype}, expected {dtype}")
    if array.shape[0] != (attrs["steps"] if group == "full" else attrs["steps"] // attrs["resample_factor"]):
        problems.append(f"{key}: length {array.shape[0]} does not match steps = {attrs['steps']}")
    trailing = dict(FIXED_DIMS, input=dims(0, 0)["input"])     # the same in every world
    for axis, dim in enumerate(ARRAYS[name][2], start=1):
        if rollout and dim in trailing and array.shape[axis] != trailing[dim]:
            problems.append(f"{key}: dimension {dim!r} has size {array.shape[axis]}, expected {trailing[dim]}")
    # schema 1 stores did not write chunks of fill values only: a missing file is no fault there
    missing = missing_chunks(array, rows) if chunk_files else []
    if missing:
        problems.append(f"{key}: chunk file(s) missing for chunk(s) {_ranges(missing)} of the committed rows")
    step = array.chunks[0]
    bad: list[str] = []
    values = []
    for k in range(-(-rows // step)):
        if k in missing:
            continue
        try:
            values.append(array[k * step:min(rows, (k + 1) * step)])
        except Exception as exc:
            bad.append(f"chunk {k} (rows {k * step}-{min(rows, (k + 1) * step) - 1}): cannot be decoded "
                       f"({type(exc).__name__}: {exc})")
    problems += [f"{key}: {b}" for b in bad]
    if not values:
        return problems
    data = np.concatenate(values)
    if data.dtype.kind == "f" and not np.isfinite(data).all():
        row = int(np.argwhere(~np.isfinite(data))[0][0])
        problems.append(f"{key}: non-finite value at row {row} ({data[row].ravel()[:3]})")
    elif name in RANGES and data.size:
        lo, hi = RANGES[name]
        if data.min() < lo or data.max() > hi:
            problems.append(f"{key}: values in [{data.min():g}, {data.max():g}], outside [{lo:g}, {hi:g}]")
    if name == "location":
        n = attrs.get("n_locations")
        hi = n - 1 if isinstance(n, int) else None
        if data.size and (data.min() < -1 or (hi is not None and data.max() > hi)):
            problems.append(f"{key}: labels in [{data.min()}, {data.max()}], outside [-1, {hi}]")
    if name == "event":
        n = attrs.get("n_events")
        if data.size and (data.min() < 0 or (isinstance(n, int) and data.max() > n)):
            problems.append(f"{key}: labels in [{data.min()}, {data.max()}], outside [0, {n}]")
    return problems


def _ranges(indices: list[int]) -> str:
    """``[1, 2, 3, 7]`` as ``1-3, 7``."""
    out, start = [], indices[0]
    for a, b in zip(indices, indices[1:] + [None]):
        if b != a + 1:
            out.append(f"{start}" if start == a else f"{start}-{a}")
            start = b
    return ", ".join(out)
