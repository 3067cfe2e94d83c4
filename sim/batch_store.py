"""The stores of a batch, written by worker processes while the device computes.

One MJX batch yields a chunk for every element at once; each element has its own
store (``store.StoreWriter``). Writing thousands of small Zarr stores costs far more
Python time per chunk than a GPU needs to compute the next one, so the stores are
split into contiguous shards, each owned by one spawned worker process that keeps its
``StoreWriter`` objects (and their locks) for the whole run.

The workers open (or create) their stores while the caller goes on; ``write_chunk``
hands chunk k to the workers and returns at once, after waiting for chunk k - 1 to be
committed: host memory holds at most two chunks, and the
writes of chunk k overlap the device's computing of chunk k + 1. With
``workers=0`` the same shard code runs in this process (small batches, tests).

A worker never decides anything on its own: its stores commit each chunk together by
``store.write_chunks`` (one group commit, one sync), so a run killed at any moment, or a
power loss, leaves every store resumable.
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import numpy as np

from .processes import cpu_children
from .store import align_stores, finish_stores, open_stores, write_chunks


class _Shard:
    """The writers of one contiguous range of batch elements."""

    def __init__(self, requests: list[tuple[str, dict]]):
        self.writers = open_stores(requests)

    def committed(self) -> list[int]:
        return [w.committed for w in self.writers]

    def align(self, done: int) -> list[dict | None]:
        """Carries at ``done`` committed steps, rewinding the stores that are one chunk ahead."""
        return align_stores(self.writers, done)

    def write_chunk(self, index: int, resampled: dict, full: dict | None, carries: list, resets: list):
        """The chunk into every store of the shard, as one group commit (``store.write_chunks``)."""
        write_chunks(self.writers, [
            (index, {k: v[b] for k, v in resampled.items()},
             None if full is None else {k: v[b] for k, v in full.items()}, carries[b], resets[b])
            for b in range(len(self.writers))])

    def finish(self) -> None:
        finish_stores(self.writers)

    def abort(self) -> None:
        for writer in self.writers:
            writer.abort()


def _serve(conn, requests) -> None:
    """Worker loop: builds a shard, then runs the commands sent over ``conn``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # the parent decides when to stop
    try:
        shard = _Shard(requests)
    except BaseException as exc:
        conn.send(("error", exc))
        return
    conn.send(("ok", None))
    while True:
        try:
            command, args = conn.recv()
        except EOFError:          # the parent died: leave the committed part as it is
            shard.abort()
            return
        try:
            result = getattr(shard, command)(*args)
        except BaseException as exc:
            shard.abort()
            conn.send(("error", exc))
            return
        conn.send(("ok", result))
        if command in ("finish", "abort"):
            return


class _LocalShard:
    """A shard run in this process, with the worker's reply protocol."""

    def __init__(self, requests):
        self.shard = _Shard(requests)
        self.reply: Any = None

    def send(self, command, *args):
        self.reply = getattr(self.shard, command)(*args)

    def receive(self):
        return self.reply

    def close(self) -> None:
        pass


class _RemoteShard:
    def __init__(self, context, requests):
        self.conn, child = context.Pipe()
        self.process = context.Process(target=_serve, args=(child, requests), daemon=True)
        self.process.start()
        child.close()
        self.waiting = True          # the construction reply

    def send(self, command, *args):
        self.conn.send((command, args))
        self.waiting = True

    def receive(self):
        try:
            status, value = self.conn.recv()
        except EOFError:
            raise RuntimeError(f"store writer process {self.process.pid} died "
                               f"(exit code {self.process.exitcode})") from None
        finally:
            self.waiting = False
        if status == "error":
            raise value
        return value

    def close(self) -> None:
        self.conn.close()
        self.process.join(timeout=60)
        if self.process.is_alive():
            self.process.kill()


class BatchStoreWriter:
    """Opens (or resumes) the stores of a batch; writes their chunks in parallel.

    Args:
      requests: per batch element, the store path and the ``StoreWriter`` keyword arguments.
      workers: processes to spread the stores over; 0 writes them in this process.
    """

    def __init__(self, requests: list[tuple[str | Path, dict]], workers: int):
        requests = [(str(path), kwargs) for path, kwargs in requests]
        n_shards = max(1, min(workers, len(requests)))
        bounds = np.linspace(0, len(requests), n_shards + 1).round().astype(int)
        self.slices = [slice(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:])]
        self.shards: list = []
        self.in_flight = False
        try:
            if workers == 0:
                self.shards = [_LocalShard(requests)]
            else:
                with cpu_children() as context:
                    self.shards = [_RemoteShard(context, requests[s]) for s in self.slices]
                # the workers open their stores while the caller goes on (compiling, the
                # first chunk); the first call that needs them waits for their replies
                self.in_flight = True
        except BaseException:
            self.abort()
            raise

    def _broadcast(self, command: str, per_shard=None) -> None:
        for i, shard in enumerate(self.shards):
            shard.send(command, *(per_shard(self.slices[i]) if per_shard else ()))

    def _gather(self) -> list:
        """Replies of every shard, in batch order; the first error is raised after all replied."""
        replies, error = [], None
        for shard in self.shards:
            try:
                replies.append(shard.receive())
            except BaseException as exc:
                error = error or exc
        if error is not None:
            raise error
        return replies

    def _call(self, command: str, per_shard=None) -> list:
        self.wait()
        self._broadcast(command, per_shard)
        return [x for reply in self._gather() for x in (reply or [])]

    @property
    def committed(self) -> list[int]:
        return self._call("committed")

    def align(self, done: int) -> list[dict | None]:
        """Puts every store at ``done`` committed steps; returns their carries there."""
        return self._call("align", lambda s: (done,))

    def write_chunk(self, index: int, resampled: dict, full: dict | None, carries: list,
                    resets: list[list[int]]) -> None:
        """Waits for the previous chunk's commits, then hands this one to the workers.

        ``resampled``, ``full``: (B, T, ...) arrays; ``carries``, ``resets``: one per element."""
        self.wait()
        self._broadcast("write_chunk", lambda s: (
            index, {k: v[s] for k, v in resampled.items()},
            None if full is None else {k: v[s] for k, v in full.items()}, carries[s], resets[s]))
        self.in_flight = True

    def wait(self) -> None:
        """Returns once every store is open and every chunk handed over is committed
        (raising a worker's error)."""
        if self.in_flight:
            self.in_flight = False
            self._gather()

    def finish(self) -> None:
        self._call("finish")
        self._close()

    def abort(self) -> None:
        """Stops the workers, leaving every store's committed part as it is."""
        for shard in self.shards:
            try:
                if getattr(shard, "waiting", False):
                    shard.receive()
            except BaseException:
                pass
            try:
                shard.send("abort")
                shard.receive()
            except BaseException:
                pass
        self._close()

    def _close(self) -> None:
        for shard in self.shards:
            shard.close()
        self.shards = []
