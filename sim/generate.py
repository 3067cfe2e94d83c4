"""Generating a labelled dataset: rollout -> resampling -> Zarr store."""

from __future__ import annotations

import dataclasses
import functools
import json

import numpy as np
from importlib import metadata
from pathlib import Path

from tqdm import tqdm

from rcnav.kinds import Backend, BackendChoice, one_of, values

from .backend_c import rollout_c, rollout_c_batch
from .batch_store import BatchStoreWriter
from .config import ConfigError, RolloutConfig
from .mjx_import import load_mjx
from .processes import cpu_process_pool
from .schema import dims as schema_dims
from .start import start_pose
from .store import StoreExistsError, StoreWriter, committed_steps, is_complete
from .world import SimWorld, make_world

MAX_BATCH = 1_000_000      # stores of one batch (one folder)
# C rollouts stepped in lockstep by one process (``backend_c.rollout_c_batch``): the numpy
# part of a step is shared by the group; 64 holds a group's chunks in ~200 MB at full rate
LOCKSTEP = 64
# modules of rcnav.sim that do not change what a rollout writes (left out of code_fingerprint)
NOT_DATA_CODE = ("check.py", "dataset.py", "processes.py", "determinism.py", "exploration.py", "mjx_import.py")
VERSIONED = ("rcnav", "mujoco", "mujoco-mjx", "jax", "numpy", "zarr", "dm-control")


@functools.cache
def versions() -> dict[str, str]:
    out = {}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


@functools.cache
def code_fingerprint() -> str:
    """A digest of the code that makes a dataset (the modules of ``rcnav.mjcf`` and
    ``rcnav.sim`` but those that only read, check or schedule stores): stores record it, so
    that a store written by other code is never resumed or reused as if this code had
    written it."""
    import hashlib
    from importlib import resources

    digest = hashlib.sha256()
    for package in ("rcnav.mjcf", "rcnav.sim"):
        for item in sorted(resources.files(package).iterdir(), key=lambda f: f.name):
            if item.name.endswith(".py") and item.name not in NOT_DATA_CODE:
                digest.update(f"{package}.{item.name}\0".encode() + item.read_bytes())
    return digest.hexdigest()[:16]


def spec_json(world: SimWorld) -> dict:
    """The world's spec as plain JSON data, as stores record it."""
    return json.loads(json.dumps(dataclasses.asdict(world.spec)))


def store_attrs(world: SimWorld, config: RolloutConfig, backend: str, spec: dict | None = None) -> dict:
    """A rollout store's ``rcnav`` attributes; ``spec``: ``spec_json(world)``, computed once by
    callers that write many stores of one world (it is most of the cost)."""
    return {"config": config.to_dict(), "world": spec_json(world) if spec is None else spec,
            "seed": config.seed, "backend": backend,
            "start_pose": start_pose(world.spec, config.seed, config.start).tolist(),   # x, y [m], heading [rad]
            "versions": versions(), "code": code_fingerprint(),
            "n_locations": len(world.spec.location_points), "n_events": len(world.spec.events)}


def _writer_kwargs(world: SimWorld, config: RolloutConfig, backend: str, overwrite: bool,
                   spec: dict | None = None) -> dict:
    """``StoreWriter`` arguments of a rollout store (``spec``: as for ``store_attrs``)."""
    p = world.params
    return dict(steps=config.steps, chunk_steps=config.chunk_steps, factor=config.resample_factor,
                dims=schema_dims(p.obstacle_p0.shape[0], p.target_xy.shape[0]),
                attrs=store_attrs(world, config, backend, spec), full_rate=config.full_rate, overwrite=overwrite)


def store_name(world: str, seed: int) -> str:
    """File name of batch element with this seed under the output folder."""
    return f"{Path(world).stem}_seed{seed}.zarr"


def generate(config: RolloutConfig, out: str | Path, *, overwrite: bool = False,
             progress: bool = True, world: SimWorld | None = None) -> Path:
    """Runs one rollout with the C backend and writes it to the store ``out``.

    An incomplete store at ``out`` written by the same command is resumed from its last
    committed chunk; a complete one is refused unless ``overwrite``.

    Returns:
      The store path.
    """
    world = world or make_world(config.world, config.resample_factor)
    config.validate(len(world.spec.location_points))
    writer = StoreWriter(out, **_writer_kwargs(world, config, "c", overwrite))
    start_chunk = writer.committed // config.chunk_steps     # > 0 when resuming
    try:
        with tqdm(total=config.steps, initial=writer.committed, unit="step", unit_scale=True,
                  disable=not progress, desc=f"{world.spec.name} seed {config.seed}") as bar:
            for chunk in rollout_c(world, config, start_chunk, writer.carry):
                writer.write_chunk(chunk.index, chunk.resampled, chunk.full if config.full_rate else None,
                                   chunk.carry, chunk.resets)
                bar.update(chunk.full["pose"].shape[0])
        writer.finish()
    except BaseException:
        writer.abort()
        raise
    return Path(out)


def _generate_group(args) -> int:
    """One process's share of a C batch: a group of consecutive seeds in lockstep (one alone
    as ``generate``); returns the number of rollouts."""
    config, paths, overwrite = args
    # stores of an interrupted run resume in runs of equal progress: a group formed anew (say on
    # a machine with other cores) may hold stores of several old groups, chunks apart
    done = [0 if overwrite else committed_steps(p) for p in paths]
    first = 0
    for b in range(1, len(paths) + 1):
        if b == len(paths) or done[b] != done[first]:
            run = dataclasses.replace(config, seed=config.seed + first)
            if b - first == 1:
                generate(run, paths[first], overwrite=overwrite, progress=False)
            else:
                world = make_world(config.world, config.resample_factor)
                _write_batch(world, run, paths[first:b], "c", overwrite, progress=False, writers=0)
            first = b
    return len(paths)


def lockstep_groups(batch: int, workers: int) -> list[range]:
    """Consecutive batch elements split into groups of at most ``LOCKSTEP``, as even as
    possible and at least one per worker (every core busy)."""
    n = min(batch, max(workers, -(-batch // LOCKSTEP)))
    bounds = [round(i * batch / n) for i in range(n + 1)]
    return [range(a, b) for a, b in zip(bounds, bounds[1:])]


def _write_batch(world: SimWorld, config: RolloutConfig, paths: list[Path], backend: str, overwrite: bool,
                 progress: bool, writers: int, on_chunk=None) -> None:
    """Runs the rollouts of seeds ``config.seed ..`` as one batch (``rollout_mjx`` or
    ``rollout_c_batch``) into one store each, resuming the stores of an interrupted run."""
    batch = len(paths)
    configs = [dataclasses.replace(config, seed=config.seed + b) for b in range(batch)]
    fresh = not any(p.exists() for p in paths)
    spec = spec_json(world)
    stores = BatchStoreWriter([(p, _writer_kwargs(world, c, backend, overwrite, spec))
                               for c, p in zip(configs, paths)], writers)
    try:
        if fresh:        # nothing to resume: the rollouts start while the workers create the stores
            done, carries = 0, None
        else:
            # Resume: the stores of a batch commit one after another, so a kill can leave them
            # one chunk apart; all continue from the earliest commit (each keeps two carries).
            done = min(stores.committed)
            carries = stores.align(done)
        start_chunk = done // config.chunk_steps
        if backend == "mjx":
            from .backend_mjx import rollout_mjx
            chunks = rollout_mjx(world, config, batch, start_chunk, carries if done else None)
        else:
            chunks = rollout_c_batch(world, config, batch, start_chunk, carries if done else None)
        with tqdm(total=config.steps * batch, initial=done * batch, unit="step", unit_scale=True,
                  disable=not progress, desc=f"{world.spec.name} {backend} x{batch}") as bar:
            for chunk in chunks:
                start = chunk.index * config.chunk_steps
                stores.write_chunk(chunk.index, chunk.resampled, chunk.full, chunk.carry,
                                   [(start + np.flatnonzero(r)).tolist() for r in chunk.resets])
                bar.update(chunk.resets.shape[1] * batch)
                if on_chunk is not None:
                    on_chunk(chunk.index)
            stores.finish()
    except BaseException:
        stores.abort()
        raise


def default_backend(batch: int) -> str:
    """``mjx`` for large batches on a GPU, ``c`` (processes over the cores) otherwise."""
    import jax

    return "mjx" if batch >= 64 and jax.default_backend() == "gpu" else "c"


def generate_batch(config: RolloutConfig, out_dir: str | Path, batch: int, *, backend: BackendChoice = "auto",
                   overwrite: bool = False, progress: bool = True,
                   writers: int | None = None, on_chunk=None) -> list[Path]:
    """Generates ``batch`` rollouts, seeds ``config.seed .. config.seed + batch - 1``, one store
    each: ``out_dir/<world>_seed<seed>.zarr``.

    Args:
      backend: ``c`` (groups of up to ``LOCKSTEP`` consecutive seeds stepped in lockstep, one
        process per core), ``mjx`` (one vmapped batch), or ``auto``.
      writers: with ``mjx``, processes writing the stores (0: this process); by default none
        below a batch of 64, else one per core but one. They are spawned: a script calling
        this needs the ``if __name__ == "__main__":`` guard, as for any multiprocessing.
      on_chunk: called with the chunk index once a chunk is handed to the writers (mjx).
    """
    import os

    if isinstance(batch, bool) or not isinstance(batch, int) or not 1 <= batch <= MAX_BATCH:
        raise ConfigError(f"batch = {batch!r}: must be an integer in [1, {MAX_BATCH}]")
    if config.seed + batch > 2**32:
        raise ConfigError(f"batch = {batch}: seeds {config.seed}..{config.seed + batch - 1} pass 2**32 - 1")
    if backend == "auto":
        backend = default_backend(batch)
    if backend not in values(Backend):
        raise ConfigError(f"backend = {backend!r}: must be {one_of(BackendChoice)}")
    if backend == "mjx":
        load_mjx()        # a mismatched mujoco / mujoco-mjx pair stops here, before any output
    world = make_world(config.world, config.resample_factor)
    config.validate(len(world.spec.location_points))
    out_dir = Path(out_dir)
    seeds = [config.seed + b for b in range(batch)]
    paths = [out_dir / store_name(config.world, s) for s in seeds]
    configs = [dataclasses.replace(config, seed=s) for s in seeds]
    if not overwrite:     # refuse before anything runs (incomplete stores are resumed)
        for path in paths:
            if path.exists() and (is_complete(path) or not path.is_dir()):
                raise StoreExistsError(f"output {str(path)!r}: exists (complete); pass --overwrite "
                                       "to replace it")
    if backend == "c":
        if batch == 1:
            return [generate(configs[0], paths[0], overwrite=overwrite, progress=progress, world=world)]
        workers = min(batch, os.cpu_count() or 1)
        groups = lockstep_groups(batch, workers)
        tasks = [(configs[g[0]], paths[g[0]:g[-1] + 1], overwrite) for g in groups]
        with cpu_process_pool(workers) as pool, \
                tqdm(total=batch, unit="rollout", disable=not progress, desc=f"{world.spec.name} c") as bar:
            for n in pool.map(_generate_group, tasks):
                bar.update(n)
        return paths
    # writer processes: one per core but one (the parent feeds the device)
    if writers is None:
        writers = 0 if batch < 64 else max(1, min(32, (os.cpu_count() or 2) - 1))
    _write_batch(world, config, paths, "mjx", overwrite, progress, writers, on_chunk)
    return paths
