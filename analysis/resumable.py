"""Result folders that a killed run continues (``rcnav sweep``, ``rcnav baselines``): a CSV of
rows rewritten atomically after each unit of work, beside a JSON of what the rows depend on."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path


def claim_folder(out: Path, name: str, identity: dict, outputs: list[Path], overwrite: bool, error: type,
                 what: str) -> None:
    """Makes ``out`` the folder of a run with ``identity``: with ``overwrite`` the ``outputs`` are
    removed first; else a ``NAME.csv`` without its ``NAME.json``, or one of another identity, is
    refused (``error``, naming what differs). Writes ``NAME.json``."""
    out.mkdir(parents=True, exist_ok=True)
    meta, rows = out / f"{name}.json", out / f"{name}.csv"
    identity = json.loads(json.dumps(identity))
    if overwrite:
        for old in outputs:
            old.unlink(missing_ok=True)
    elif rows.exists() and not meta.exists():
        raise error(f"--out {str(out)!r}: holds a {name}.csv without its {name}.json (what its rows were "
                    "computed from); pass --overwrite to start it anew")
    if meta.exists() and not overwrite:
        before = json.loads(meta.read_text())
        if before != identity:
            diff = ", ".join(f"{k} {before.get(k)!r} -> {v!r}" for k, v in identity.items() if before.get(k) != v)
            raise error(f"--out {str(out)!r}: holds {what} of another configuration ({diff}); "
                        "pass --overwrite to start it anew")
    meta.write_text(json.dumps(identity))


def write_rows(path: Path, rows: list[dict], columns) -> None:
    """All rows, atomically (a kill leaves the previous file whole)."""
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(columns))
        w.writeheader()
        for row in rows:
            w.writerow({k: row[k] for k in columns})
    os.replace(tmp, path)
