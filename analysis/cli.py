"""The ``rcnav`` command line.

Every failure the user can cause (an unknown world, a malformed layout or config,
an output that exists, a broken store) ends in one line ``rcnav: error: ...`` naming
the field and the value, and exit status 2; nothing already written is changed.
"""

from __future__ import annotations

import argparse
import os
import sys
import tomllib
from pathlib import Path


class UserError(Exception):
    """An error in what the user asked for, reported as one line."""


def _positive_int(text: str) -> int:
    try:
        value = int(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{value} must be > 0")
    return value


def _nonneg_int(text: str) -> int:
    try:
        value = int(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} must be >= 0")
    return value


def _load_config_file(path: str | None) -> dict:
    if path is None:
        return {}
    try:
        data = tomllib.loads(Path(path).read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise UserError(f"--config {path!r}: not found") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"--config {path!r}: not valid TOML ({exc})") from None
    return data.get("rollout", data)


def _kidnap(text: str) -> tuple[int, int]:
    try:
        step, location = (int(v) for v in text.split(":"))
    except ValueError:
        raise UserError(f"--kidnap {text!r}: must be STEP:LOCATION, two integers") from None
    return step, location


def cmd_generate(args) -> int:
    from sim.config import RolloutConfig
    from sim.generate import generate

    data = _load_config_file(args.config)
    for key in ("world", "steps", "seed", "chunk_steps"):
        value = getattr(args, key)
        if value is not None:
            data[key] = value
    if args.no_full_rate:
        data["full_rate"] = False
    if args.no_noise:
        data["noise"] = False
    if args.kidnap:
        data["kidnap"] = [_kidnap(k) for k in args.kidnap]
    config = RolloutConfig.from_dict(data)
    out = Path(args.out)
    if args.batch == 1 and args.backend in ("c", "auto"):
        path = generate(config, out, overwrite=args.overwrite, progress=not args.quiet)
        print(f"wrote {path}")
        return 0
    from sim.generate import generate_batch

    paths = generate_batch(config, out, args.batch, backend=args.backend, overwrite=args.overwrite,
                           progress=not args.quiet)
    print(f"wrote {len(paths)} stores under {out}/")
    return 0


def cmd_worlds(args) -> int:
    import mjcf

    for name in mjcf.world_names():
        spec = mjcf.load_world(name)
        w, h = spec.size
        print(f"{name:16s} {w:.1f} x {h:.1f} m  {len(spec.location_points):3d} locations  "
              f"{len(spec.events)} events  {len(spec.obstacles):2d} obstacles  {spec.paper}")
    return 0


def cmd_show_world(args) -> int:
    import mjcf
    from analysis.world_plot import save_world_png

    spec = mjcf.load_world(args.world)
    _check_new(args.out, args.overwrite)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    save_world_png(spec, args.out)
    print(f"wrote {args.out}")
    return 0


def cmd_export_world(args) -> int:
    import mjcf

    spec = mjcf.load_world(args.world)
    _check_new(args.out, args.overwrite)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(mjcf.to_xml(spec))
    print(f"wrote {args.out} (load keyframe 'start' for the robot's start pose)")
    return 0


def _check_new(path: str, overwrite: bool) -> None:
    if os.path.exists(path) and not overwrite:
        raise UserError(f"--out {path!r}: exists; pass --overwrite to replace it")


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="rcnav", description=__doc__.splitlines()[0])
    sub = top.add_subparsers(dest="command", required=True)

    g = sub.add_parser("generate", help="run one rollout and write its labelled dataset (Zarr)")
    g.add_argument("--world", help="world name (see `rcnav worlds`) or path to a world .toml")
    g.add_argument("--steps", type=_positive_int, help="control steps at full rate")
    g.add_argument("--seed", type=_nonneg_int)
    g.add_argument("--chunk-steps", dest="chunk_steps", type=_positive_int)
    g.add_argument("--config", help="TOML file with rollout settings ([rollout] table)")
    g.add_argument("--kidnap", action="append", metavar="STEP:LOCATION",
                   help="move the robot to a location point at a step (repeatable)")
    g.add_argument("--no-full-rate", action="store_true", help="store resampled data only")
    g.add_argument("--no-noise", action="store_true", help="no Gaussian noise on distances")
    g.add_argument("--backend", choices=("c", "mjx", "auto"), default="auto",
                   help="c: C MuJoCo, one process per core; mjx: one vmapped batch (GPU); "
                        "auto: mjx for batches >= 64 on a GPU, else c")
    g.add_argument("--batch", type=_positive_int, default=1,
                   help="rollouts with seeds SEED..SEED+B-1; with B > 1 (or --backend mjx) --out is a "
                        "folder holding <world>_seed<S>.zarr")
    g.add_argument("--out", required=True, help="output store (NAME.zarr), or folder for a batch")
    g.add_argument("--overwrite", action="store_true")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(run=cmd_generate)

    w = sub.add_parser("worlds", help="list the shipped worlds")
    w.set_defaults(run=cmd_worlds)

    s = sub.add_parser("show-world", help="draw a world top-down (PNG)")
    s.add_argument("world")
    s.add_argument("--out", required=True)
    s.add_argument("--overwrite", action="store_true")
    s.set_defaults(run=cmd_show_world)

    e = sub.add_parser("export-world", help="write a world as a stand-alone MJCF file")
    e.add_argument("world")
    e.add_argument("--out", required=True)
    e.add_argument("--overwrite", action="store_true")
    e.set_defaults(run=cmd_export_world)
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    from mjcf.spec import SpecError
    from sim.backend_c import PhysicsError
    from sim.config import ConfigError
    from sim.store import StoreError

    try:
        return args.run(args)
    except (UserError, SpecError, ConfigError, StoreError, PhysicsError) as exc:
        print(f"rcnav: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rcnav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
