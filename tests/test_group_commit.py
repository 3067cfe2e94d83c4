"""The stores of a batch shard commit as a group: at every sync point, a commit marker put in
place since the previous sync was itself on disk at that sync (as its temporary file), with
every chunk file, carry and attribute it names (a power loss can lose the newest commit,
never make a store name data that is not on disk); a carry is removed only once no synced
marker names it; and a shard syncs once per chunk whatever its number of stores."""

import hashlib
import json
from pathlib import Path

import numpy as np

from rcnav.sim import store as store_module
from rcnav.sim.batch_store import BatchStoreWriter
from rcnav.sim.schema import dims
from rcnav.sim.store import MARKER

STEPS, CHUNK, FACTOR, STORES = 600, 200, 10, 3


def snapshot(root: Path) -> tuple[dict[str, str], dict[str, dict]]:
    """(digest of every file, every store's commit marker) as they are now."""
    files = {str(f.relative_to(root)): hashlib.sha256(f.read_bytes()).hexdigest()
             for f in sorted(root.rglob("*")) if f.is_file()}
    markers = {m.parent.name: json.loads(m.read_text()) for m in root.glob(f"*/{MARKER}")}
    return files, markers


def relied_on(files: dict[str, str], store: str, marker: dict) -> list[str]:
    """The files a store's marker counts on: the chunk files of its committed chunks, its carry,
    and, once complete, its root attributes."""
    chunks = marker["committed_steps"] // CHUNK
    out = [k for k in files if k.startswith(store + "/resampled/") and "/c/" in k
           and int(k.split("/c/")[1].split("/")[0]) < chunks]
    if marker.get("carry"):
        out.append(f"{store}/{marker['carry']}")
    if marker["complete"]:
        out.append(f"{store}/zarr.json")
    return out


def test_markers_name_only_synced_files_and_a_shard_syncs_once_per_chunk(tmp_path, monkeypatch):
    snapshots = []
    sync = lambda: snapshots.append(snapshot(tmp_path))                  # noqa: E731
    monkeypatch.setattr(store_module, "sync_to_disk", sync)
    kwargs = dict(steps=STEPS, chunk_steps=CHUNK, factor=FACTOR, dims=dims(11, 0), attrs={"test": True},
                  full_rate=False)
    writer = BatchStoreWriter([(tmp_path / f"s{b}.zarr", kwargs) for b in range(STORES)], workers=0)
    rng = np.random.default_rng(0)
    arrays = writer.shards[0].shard.writers[0].arrays
    for index in range(STEPS // CHUNK):
        resampled = {name: (rng.normal(size=(STORES, CHUNK // FACTOR) + a.shape[1:]) * 100).astype(a.dtype)
                     for (_, name), a in arrays.items()}
        # pose and contact feed the exploration figures written at finish: keep them plausible
        resampled["location"] = rng.integers(0, 4, resampled["location"].shape).astype(resampled["location"].dtype)
        writer.write_chunk(index, resampled, None, [{"x": np.arange(3) + index}] * STORES, [[]] * STORES)
    writer.finish()

    assert len(snapshots) == 1 + STEPS // CHUNK + 2        # open, one per chunk, two at finish
    markers_seen = 0
    for (prev, prev_markers), (cur, cur_markers) in zip(snapshots, snapshots[1:]):
        for b in range(STORES):
            store = f"s{b}.zarr"
            marker, before = cur_markers[store], prev_markers[store]
            if marker != before:
                markers_seen += 1
                assert prev.get(f"{store}/{MARKER}.tmp") == cur[f"{store}/{MARKER}"], (store, marker)
                for f in relied_on(cur, store, marker):
                    assert prev.get(f) == cur[f], (store, marker, f)     # on disk at the previous sync
            if before.get("carry") and not marker["complete"]:
                assert f"{store}/{before['carry']}" in cur, (store, before)   # removed only once unnamed
    assert markers_seen == STORES * (STEPS // CHUNK + 1)          # every commit and every completion
