"""Zarr v3 dataset stores: one per rollout, written chunk by chunk, never read as valid when partial.

Layout of a store ``NAME.zarr``::

    zarr.json                 root group; attrs["rcnav"] = config, world, seed, backend, versions,
                              the code fingerprint (``generate.code_fingerprint``)
                              and, once finished, the exploration figures (sim.exploration)
    resampled/<array>         one sample per ``resample_factor`` control steps
    full/<array>              every control step (optional)
    rcnav_commit.json         commit marker: steps committed, complete flag (atomic rename)
    rcnav_carry_<chunk>.npz   the rollout's carry after a committed chunk (while writing only)
    rcnav.lock                advisory lock held by the writer (fcntl.flock; empty)

Every chunk is checksummed (zarr's crc32c codec, verified on read) and has a file,
even one of fill values only, so a missing chunk file is detected, not read as zeros. The writer
writes chunk k of every array, then rewrites the commit marker through a temporary
file and ``os.replace``: a chunk counts only once the marker names it, so a write
killed half way leaves a store whose committed part is intact. A second writer
finds the lock taken and refuses.

Durability (power loss, not only a killed process) is a group commit: the stores written
together (``write_chunks``: one batch shard's stores) write their chunk files, carries and
new markers (as temporary files), one ``os.sync`` puts all of it on disk, and only then are
the markers renamed into place (those renames reach the disk with the next sync; two
carries are kept, so the last synced marker's carry is always there). A store on disk thus
never names a chunk or a carry that is not on disk, at one sync per chunk for one or
thousands of stores (one ``fsync`` per file cost a third of a writer's time at a batch of
4,096 on an H100 host: bench/results/group-commit-h100-host.md).

Resuming: with each commit the writer saves the rollout's carry (physics state,
keys, controller and obstacle state) next to the marker. Opening an incomplete store
with the same metadata (the same command, world and code fingerprint) resumes it from the last
committed chunk;
the carry files are removed when the store is finished, so a resumed store ends
byte-identical to an uninterrupted one.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import fcntl
import json
import os
import shutil
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import zarr
from zarr.codecs import Crc32cCodec, ZstdCodec
from zarr.core.buffer import default_buffer_prototype
from zarr.core.group import GroupMetadata
from zarr.core.sync import sync

from rcnav.errors import RcnavError

from .schema import FILL, SCHEMA, description

MARKER = "rcnav_commit.json"
CARRY = "rcnav_carry_{:06d}.npz"
LOCK = "rcnav.lock"
SCHEMA_VERSION = 2         # 2: every chunk has a file, even one of fill values only
# Zarr skips writing a chunk that holds only the fill value and reads a missing chunk as
# fill values; writing every chunk makes a missing chunk file detectable as corruption.
ARRAY_CONFIG = {"write_empty_chunks": True}


def chunk_shape(rows: int, shape: tuple[int, ...]) -> tuple[int, ...]:
    """Chunks of ``rows`` time steps over the whole of the trailing dimensions; an empty
    trailing dimension (a world without obstacles) gets chunks of 1 (zarr >= 3.4 refuses 0)."""
    return (rows,) + tuple(max(1, n) for n in shape[1:])

# name: (dtype at full rate, dtype resampled, dimension names after "time"), from the schema
ARRAYS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    name: (f.full, f.resampled, f.dims) for name, f in SCHEMA.items()}


class StoreError(RcnavError, RuntimeError):
    """A dataset store that cannot be written or read; the message names the path."""


class StoreExistsError(StoreError):
    pass


class StoreLockedError(StoreError):
    pass


class StoreWriteError(StoreError):
    """The operating system refused a write (disk full, quota, I/O error)."""


def _write_error(path: Path, what: str, exc: OSError, committed: int | None) -> StoreWriteError:
    reason = "disk full" if exc.errno == errno.ENOSPC else (exc.strerror or type(exc).__name__)
    kept = ("" if committed is None else
            f"; its {committed} committed steps are kept: free space and run the same command to resume")
    return StoreWriteError(f"store {str(path)!r}: cannot write {what} ({reason}){kept}")


def _write_json_atomic(path: Path, data: dict) -> None:
    """Replaces ``path`` whole (never half written); durable after the next ``sync_to_disk``."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        json.dump(data, f, sort_keys=True, indent=1)
    os.replace(tmp, path)


def sync_to_disk() -> None:
    """Makes every write so far durable: the sync point of the stores' group commits."""
    os.sync()


def read_marker(path: str | Path) -> dict:
    path = Path(path)
    try:
        return json.loads((path / MARKER).read_text())
    except FileNotFoundError:
        raise StoreError(f"store {str(path)!r}: no commit marker {MARKER} (not an rcnav store, "
                         "or its writer died before the first chunk)") from None
    except NotADirectoryError:
        raise StoreError(f"store {str(path)!r}: not a store folder (a store is a NAME.zarr folder)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise StoreError(f"store {str(path)!r}: corrupt commit marker ({exc})") from None


def is_complete(path: str | Path) -> bool:
    """Whether ``path`` holds a finished store."""
    try:
        return bool(read_marker(path).get("complete"))
    except StoreError:
        return False


def committed_steps(path: str | Path) -> int:
    """The steps ``path`` has committed (0 for no store or one without a readable marker)."""
    try:
        return int(read_marker(path).get("committed_steps", 0))
    except (StoreError, TypeError, ValueError):
        return 0


async def _write_all(writes: list[tuple[zarr.Array, slice, np.ndarray]]) -> None:
    """``array[rows] = data`` for every write, run together on zarr's event loop: most of a
    chunk write's time is zarr's per-call work (its codec and store hops), which overlaps
    across arrays. Every write ends before the first error is raised, so none is still
    running when the caller decides what the store holds."""
    done = await asyncio.gather(*(array.async_array.setitem(rows, data) for array, rows, data in writes),
                                return_exceptions=True)
    for result in done:
        if isinstance(result, BaseException):
            raise result


def _new_arrays(root: zarr.Group, steps, chunk_steps, factor, dims, full_rate) -> dict[tuple[str, str], zarr.Array]:
    """Creates a store's groups and arrays (``ARRAYS``) under ``root``."""
    arrays = {}
    groups = [("resampled", steps // factor, chunk_steps // factor)]
    if full_rate:
        groups.append(("full", steps, chunk_steps))
    for group_name, length, chunk in groups:
        group = root.create_group(group_name)
        for name, (full_dtype, res_dtype, extra) in ARRAYS.items():
            dtype = res_dtype if group_name == "resampled" else full_dtype
            if not dtype:
                continue
            shape = (length,) + tuple(dims[d] for d in extra)
            arrays[group_name, name] = group.create_array(
                name, shape=shape, chunks=chunk_shape(chunk, shape), dtype=dtype,
                fill_value=FILL.get(name, 0), compressors=[ZstdCodec(level=3), Crc32cCodec()],
                dimension_names=("time",) + extra, config=ARRAY_CONFIG,
                attributes={"description": description(name, group_name)})
    return arrays


class _Layout(NamedTuple):
    """The groups and arrays of the first store a process created for one layout (steps,
    chunks, resampling, dimensions, full rate): their metadata files are the same for every
    store of the layout (the root's attributes are not among them), so the next stores get
    copies of those files and arrays on the same metadata, without zarr's ten creations
    (22 of a store's 26 ms on the 2-core CPU; the stores' files are byte-identical to
    zarr's own, tests/test_store_writes.py)."""
    files: dict[str, bytes]                      # path in the store -> its zarr.json
    arrays: dict[tuple[str, str], zarr.Array]

    @classmethod
    def of(cls, path: Path, arrays: dict[tuple[str, str], zarr.Array]) -> _Layout:
        files = sorted({f"{g}/zarr.json" for g, _ in arrays} | {f"{g}/{n}/zarr.json" for g, n in arrays})
        return cls({f: (path / f).read_bytes() for f in files}, dict(arrays))

    def copy_to(self, path: Path, store: zarr.storage.LocalStore) -> dict[tuple[str, str], zarr.Array]:
        for relative, content in self.files.items():
            (path / relative).parent.mkdir(parents=True, exist_ok=True)
            (path / relative).write_bytes(content)
        return {(g, n): zarr.Array(zarr.AsyncArray(metadata=array.metadata, config=array.async_array.config,
                                                   store_path=zarr.storage.StorePath(store, f"{g}/{n}")))
                for (g, n), array in self.arrays.items()}


_LAYOUTS: dict[tuple, _Layout] = {}


def _group_json(attributes: dict) -> bytes:
    """A zarr v3 group's zarr.json with these attributes, as zarr writes it (its own
    serializer, without the event-loop round trips of opening a group and setting attributes:
    half of a copied store's creation)."""
    return GroupMetadata(attributes=attributes).to_buffer_dict(default_buffer_prototype())["zarr.json"].to_bytes()


class StoreWriter:
    """Writes one rollout store chunk by chunk.

    Args:
      path: the store folder.
      steps: total control steps; chunk_steps: steps per chunk; factor: resampling factor.
      dims: the size of each named trailing dimension of ``ARRAYS`` (e.g. ``{"ray": 17}``).
      attrs: JSON-able metadata stored under ``attrs["rcnav"]``.
      full_rate: also write the ``full/`` group.
      overwrite: replace an existing store (otherwise refuse).
      sync: make the new store durable before returning; ``open_stores`` passes False and
        syncs once for all its stores.
    """

    def __init__(self, path: str | Path, *, steps: int, chunk_steps: int, factor: int,
                 dims: dict[str, int], attrs: dict[str, Any], full_rate: bool, overwrite: bool = False,
                 sync: bool = True):
        self.path = Path(path)
        self.steps, self.chunk_steps, self.factor = steps, chunk_steps, factor
        self.full_rate = full_rate
        self.carry: dict[str, np.ndarray] | None = None   # set when resuming
        self.physics_resets: list[int] = []    # steps at which the physics guard reset the rollout
        meta = {**attrs, "schema_version": SCHEMA_VERSION, "steps": steps, "resample_factor": factor,
                "chunk_steps": chunk_steps, "full_rate": full_rate}
        if self.path.exists():
            if not self.path.is_dir():
                raise StoreExistsError(f"output {str(self.path)!r}: exists and is not a store folder")
            if not overwrite:
                if is_complete(self.path):
                    raise StoreExistsError(f"output {str(self.path)!r}: exists (complete); pass "
                                           "--overwrite to replace it")
                self._resume(meta)
                return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            self._lock()             # refuse to replace a store another process is writing
            self._unlock()
            shutil.rmtree(self.path)
        self.path.mkdir()
        self._lock()
        try:
            self._create(meta, steps, chunk_steps, factor, dims, full_rate)
            if sync:
                sync_to_disk()
        except OSError as exc:       # a store that never committed anything: nothing to keep
            self._unlock()
            shutil.rmtree(self.path, ignore_errors=True)
            raise _write_error(self.path, "its metadata", exc, None) from None

    def _create(self, meta, steps, chunk_steps, factor, dims, full_rate) -> None:
        store = zarr.storage.LocalStore(self.path)
        key = (steps, chunk_steps, factor, tuple(sorted(dims.items())), full_rate)
        if key in _LAYOUTS:
            (self.path / "zarr.json").write_bytes(_group_json({"rcnav": meta}))
            self.arrays = _LAYOUTS[key].copy_to(self.path, store)
        else:
            root = zarr.open_group(store, mode="a", zarr_format=3)
            root.attrs["rcnav"] = meta
            self.arrays = _new_arrays(root, steps, chunk_steps, factor, dims, full_rate)
            _LAYOUTS[key] = _Layout.of(self.path, self.arrays)
        self.committed = 0
        _write_json_atomic(self.path / MARKER, self._marker(0, [], False))

    def _resume(self, meta: dict) -> None:
        """Re-opens an incomplete store written by the same command, at its last commit."""
        def refuse(why: str) -> StoreExistsError:
            return StoreExistsError(f"output {str(self.path)!r}: exists (incomplete) but {why}; pass "
                                    "--overwrite to replace it")
        try:
            marker = read_marker(self.path)
        except StoreError as exc:
            raise refuse(f"cannot be resumed ({exc})") from None
        self._lock()
        try:
            root = zarr.open_group(zarr.storage.LocalStore(self.path), mode="r+")
            stored = json.loads(json.dumps(dict(root.attrs).get("rcnav", {})))
            stored.pop("physics_resets", None)
            stored.pop("exploration", None)          # written at finish, before the final marker
            wanted = json.loads(json.dumps(meta))
            if stored != wanted:
                diff = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
                raise refuse(f"was written by another command or version (differs in: {', '.join(diff)})")
            self.committed = int(marker["committed_steps"])
            self.physics_resets = [int(s) for s in marker.get("physics_resets", [])]
            if self.committed:
                name = marker.get("carry")
                try:
                    with np.load(self.path / name) as f:
                        self.carry = {k: f[k] for k in f.files}
                except (TypeError, OSError, ValueError) as exc:
                    raise refuse(f"its carry file {name!r} cannot be read ({exc})") from None
            self.arrays = {(g, n): root[f"{g}/{n}"].with_config(ARRAY_CONFIG) for g in ("resampled", "full")
                           if g in root for n in ARRAYS if f"{g}/{n}" in root}
        except BaseException:
            self._unlock()
            raise

    def _lock(self) -> None:
        self._lock_file = open(self.path / LOCK, "a+")
        try:
            fcntl.flock(self._lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            self._lock_file.close()
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                raise StoreLockedError(f"store {str(self.path)!r}: another process is writing it") from None
            raise

    def _unlock(self) -> None:
        fcntl.flock(self._lock_file, fcntl.LOCK_UN)
        self._lock_file.close()

    def _marker(self, committed: int, physics_resets: list[int], complete: bool, carry: str | None = None) -> dict:
        out = {"committed_steps": committed, "steps": self.steps, "chunk_steps": self.chunk_steps,
               "complete": complete, "schema_version": SCHEMA_VERSION, "physics_resets": physics_resets}
        if carry:
            out["carry"] = carry
        return out

    def _stage_marker(self, committed: int, physics_resets: list[int], complete: bool,
                      carry: str | None = None) -> None:
        """Writes the marker of a commit to come as a temporary file, which ``_publish``
        renames once a sync has put it and what it names on disk."""
        self._pending = (committed, physics_resets)
        with open(self.path / (MARKER + ".tmp"), "w") as f:
            json.dump(self._marker(committed, physics_resets, complete, carry), f, sort_keys=True, indent=1)

    def _publish(self) -> None:
        os.replace(self.path / (MARKER + ".tmp"), self.path / MARKER)
        self.committed, self.physics_resets = self._pending

    def _carry_files(self) -> list[Path]:
        return sorted(self.path.glob("rcnav_carry_*.npz"))

    def write_chunk(self, index: int, resampled: dict[str, np.ndarray], full: dict[str, np.ndarray] | None,
                    carry: dict[str, np.ndarray] | None = None, resets: list[int] = ()):
        """Writes chunk ``index`` of every array, saves the carry after it, then commits both
        (``write_chunks`` for this store alone).

        ``resets``: steps of this chunk at which the physics guard reset the rollout.

        Raises:
          StoreWriteError: the system refused a write (disk full, ...); the store keeps its
            earlier commits and resumes from them.
        """
        write_chunks([self], [(index, resampled, full, carry, resets)])

    def _stage(self, index, resampled, full, carry, resets) -> None:
        """Writes chunk ``index`` of every array and the carry after it; commits nothing."""
        start = index * self.chunk_steps
        if start != self.committed:
            raise StoreError(f"store {str(self.path)!r}: chunk {index} out of order "
                             f"(committed {self.committed} steps)")
        length = min(self.chunk_steps, self.steps - start)
        writes = []
        for (group, name), array in self.arrays.items():
            data = resampled[name] if group == "resampled" else full[name]
            lo = start // self.factor if group == "resampled" else start
            n = length // self.factor if group == "resampled" else length
            if data.shape[0] != n:
                raise StoreError(f"store {str(self.path)!r}: {group}/{name} chunk {index} has "
                                 f"{data.shape[0]} rows, expected {n}")
            if array.size:        # an empty trailing dimension (no obstacles, no targets) has no chunks
                writes.append((array, slice(lo, lo + n), np.asarray(data, dtype=array.dtype)))
        sync(_write_all(writes))
        name = None
        if carry is not None:     # named by no marker until the commit: a torn file is never read
            name = CARRY.format(index)
            with open(self.path / name, "wb") as f:
                np.savez(f, **carry)
        self._stage_marker(start + length, [s for s in self.physics_resets if s < start] + [int(s) for s in resets],
                           False, name)

    def _prune(self) -> None:
        for old in self._carry_files()[:-2]:     # the last two: a batch may rewind one chunk
            old.unlink()

    def _stage_rewind(self, committed_steps: int) -> dict[str, np.ndarray] | None:
        """Stages the marker of an earlier commit whose carry is still kept (``align_stores``);
        returns that carry (None when rewinding to the start)."""
        carry, name = None, None
        if committed_steps:
            name = CARRY.format(committed_steps // self.chunk_steps - 1)
            with np.load(self.path / name) as f:
                carry = {k: f[k] for k in f.files}
        self._stage_marker(committed_steps, [s for s in self.physics_resets if s < committed_steps], False, name)
        return carry

    def finish(self) -> None:
        """Writes the final attributes (physics resets, exploration figures) and marks the
        store complete (``finish_stores`` for this store alone)."""
        finish_stores([self])

    def _stage_finish(self) -> None:
        if self.committed != self.steps:
            raise StoreError(f"store {str(self.path)!r}: finished after {self.committed} of {self.steps} steps")
        root = zarr.open_group(zarr.storage.LocalStore(self.path), mode="r+")
        meta = {**root.attrs["rcnav"], "physics_resets": self.physics_resets}
        if all(("resampled", k) in self.arrays for k in ("location", "pose", "contact")):
            from .exploration import exploration_figures
            meta["exploration"] = exploration_figures(
                *(self.arrays["resampled", k][:] for k in ("location", "pose", "contact")),
                int(meta.get("n_locations", 0)), factor=self.factor)
        root.attrs["rcnav"] = meta
        self._stage_marker(self.committed, self.physics_resets, True)

    def _release(self) -> None:
        for old in self._carry_files():
            old.unlink()
        self._unlock()

    def abort(self) -> None:
        """Releases the lock, leaving the committed part as it is."""
        if not self._lock_file.closed:
            self._unlock()


@contextlib.contextmanager
def _reported(w: StoreWriter, what: str):
    """An OS refusal inside reported as the store's ``StoreWriteError`` (its commits kept)."""
    try:
        yield
    except OSError as exc:
        raise _write_error(w.path, what, exc, w.committed) from None


def _each(writers: list[StoreWriter], step, what) -> None:
    """``step(writer)`` for every store, each under ``_reported``."""
    for w in writers:
        with _reported(w, what):
            step(w)


def open_stores(requests: list[tuple[str | Path, dict]]) -> list[StoreWriter]:
    """``StoreWriter(path, **kwargs)`` for every request, made durable by one sync; a failure
    releases the stores already opened."""
    writers: list[StoreWriter] = []
    try:
        for path, kwargs in requests:
            writers.append(StoreWriter(path, **kwargs, sync=False))
        sync_to_disk()
    except BaseException:
        for w in writers:
            w.abort()
        raise
    return writers


def _group_commit(writers: list[StoreWriter], what: str) -> None:
    """Publishes the staged markers of ``writers`` after one sync has put them, and all that
    they name, on disk: a power loss leaves every store at its last or its new commit."""
    sync_to_disk()
    _each(writers, StoreWriter._publish, what)


def write_chunks(writers: list[StoreWriter], chunks: list[tuple]) -> None:
    """Writes and commits one chunk into each store (``chunks``: per store, the arguments of
    ``StoreWriter.write_chunk``) as one group commit: the chunk files, carries and markers
    (as temporary files) of all, one sync, the markers renamed into place; then the carries
    no longer needed are removed (two are kept: the last synced marker names one of them).
    The new markers are on disk at the next sync. A store that cannot be written keeps its
    earlier commits (and the chunk is committed in none of them)."""
    for w, chunk in zip(writers, chunks):
        with _reported(w, f"chunk {chunk[0]}"):
            w._stage(*chunk)
    _group_commit(writers, "its commit marker")
    _each(writers, StoreWriter._prune, "its old carries")


def align_stores(writers: list[StoreWriter], done: int) -> list[dict | None]:
    """Puts every store at ``done`` committed steps (a batch's stores may be one chunk apart
    after a kill) as one group commit; returns their carries there."""
    carries = []
    for w in writers:
        with _reported(w, "its rewind"):
            carries.append(w.carry if w.committed == done else w._stage_rewind(done))
    _group_commit([w for w in writers if w.committed != done], "its rewind")
    sync_to_disk()
    return carries


def finish_stores(writers: list[StoreWriter]) -> None:
    """Finishes stores as one group commit: their final attributes and complete markers, one
    sync, the markers renamed, a second sync (complete on disk when this returns); then their
    carries are removed and their locks released."""
    _each(writers, StoreWriter._stage_finish, "its completion")
    _group_commit(writers, "its completion")
    sync_to_disk()
    for w in writers:
        w._release()


LABELS = ("event", "location")


def write_label_store(path: str | Path, inputs: np.ndarray, labels: dict[str, np.ndarray],
                      attrs: dict[str, Any], overwrite: bool = False) -> Path:
    """A store holding only reservoir inputs and labels (``resampled`` group, factor 1).

    For data from other simulators or real robots (``rcnav import``): the same layout,
    codecs and commit marker as a rollout store, so ``open_dataset`` and ``rcnav train``
    read it unchanged. The store is built in a temporary folder next to ``path`` and
    moved into place at the end: an existing store is never left half replaced.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise StoreExistsError(f"output {str(path)!r}: exists; pass --overwrite to replace it")
    n = len(inputs)
    tmp = path.with_name(path.name + ".partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    root = zarr.open_group(zarr.storage.LocalStore(tmp), mode="a", zarr_format=3)
    root.attrs["rcnav"] = {**attrs, "schema_version": SCHEMA_VERSION, "steps": n, "resample_factor": 1,
                           "chunk_steps": n, "full_rate": False}
    group = root.create_group("resampled")
    chunk = min(n, 65536)
    arrays = {"inputs": np.asarray(inputs, np.float32), **{k: v for k, v in labels.items()}}
    for name, data in arrays.items():
        dtype = ARRAYS[name][1]
        group.create_array(name, shape=data.shape, chunks=chunk_shape(chunk, data.shape), dtype=dtype,
                           fill_value=FILL.get(name, 0), compressors=[ZstdCodec(level=3), Crc32cCodec()],
                           dimension_names=("time",) + ARRAYS[name][2], config=ARRAY_CONFIG,
                           attributes={"description": description(name, "resampled", imported=True)}
                           )[:] = data.astype(dtype)
    _write_json_atomic(tmp / MARKER, {"committed_steps": n, "steps": n, "chunk_steps": n, "complete": True,
                                      "schema_version": SCHEMA_VERSION, "physics_resets": []})
    sync_to_disk()            # the new store is on disk before it replaces the old one
    if path.exists():
        shutil.rmtree(path)
    os.replace(tmp, path)
    return path
