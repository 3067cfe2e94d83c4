"""Where an MJX rollout chunk's device time goes, kernel by kernel (a GPU profile).

One ``MjxRollout`` chunk program (as ``rcnav generate`` runs it: deterministic kernels
unless ``--nondeterministic``) is compiled and run once from the paper's start, then one
more chunk from the state it reached is traced with ``jax.profiler``. The device's kernel
events are summed by the HLO instruction that launched them; each instruction is named by
the source lines of the ops it fuses (the innermost Python frame of each, from the compiled
program's stack frames: MJX's ``collision_driver.py:collision:...``, our
``rays_mjx.py:cast:...``), and the tables give the time per env-step of the top
instructions and of each function (the one most of an instruction's ops come from). The
trace and the compiled program's text are kept in ``--keep`` for a closer look.

    python bench/kernel_profile.py [--world maze64] [--batch 65536] [--steps 200] [--top 30]
                                   [--nondeterministic] [--keep DIR] [--out FILE]
    python bench/kernel_profile.py --saved TRACE.json.gz CHUNK.hlo.gz [--world ...] [--batch ...] [--steps ...]
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
import re
import tempfile

import jax

from rcnav.sim.backend_mjx import MjxRollout
from rcnav.sim.config import RolloutConfig
from rcnav.sim.world import make_world
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)
from rollout import parse_with_kernels  # noqa: E402

def frame_table(hlo_text: str) -> dict[int, str]:
    """``stack_frame_id`` -> ``file.py:function:line`` of the innermost frame, from the
    compiled program's text (its FileNames, FunctionNames, FileLocations and StackFrames)."""
    tables: dict[str, dict[int, str]] = {}
    section = None
    for line in hlo_text.splitlines():
        if line in ("FileNames", "FunctionNames", "FileLocations", "StackFrames"):
            section = line
            tables[section] = {}
            continue
        m = re.match(r"^(\d+) (.*)$", line) if section else None
        if not m:
            section = None if not line.strip() else section
            continue
        tables[section][int(m.group(1))] = m.group(2)
    files = {k: os.path.basename(v.strip('"')) for k, v in tables.get("FileNames", {}).items()}
    funcs = {k: v.strip('"') for k, v in tables.get("FunctionNames", {}).items()}
    where = {}
    for k, v in tables.get("FileLocations", {}).items():
        f = dict(re.findall(r"(\w+)=(\d+)", v))
        where[k] = f"{files.get(int(f['file_name_id']), '?')}:{funcs.get(int(f['function_name_id']), '?')}:{f['line']}"
    return {k: where.get(int(dict(re.findall(r"(\w+)=(\d+)", v))["file_location_id"]), "?")
            for k, v in tables.get("StackFrames", {}).items()}


def op_sources(hlo_text: str) -> dict[str, collections.Counter]:
    """For every instruction of the compiled program, the source lines (innermost frame,
    ``file.py:function:line``) of the ops it runs: its own, and for a fusion those of every
    instruction of the fused computation it calls."""
    frames = frame_table(hlo_text)
    computations: dict[str, collections.Counter] = {}
    own: dict[str, str] = {}
    calls: dict[str, str] = {}
    current = None
    for line in hlo_text.splitlines():
        head = re.match(r"^(?:ENTRY )?%([\w.\-]+) .*\{\s*$", line)
        if head and " = " not in line:
            current = head.group(1)
            computations[current] = collections.Counter()
            continue
        m = re.match(r"^\s*(?:ROOT )?%([\w.\-]+) = ", line)
        if not m:
            continue
        frame = re.search(r"stack_frame_id=(\d+)", line)
        if frame:
            source = frames.get(int(frame.group(1)), "?")
            own[m.group(1)] = source
            if current is not None:
                computations[current][source] += 1
        called = re.search(r"calls=%([\w.\-]+)", line)
        if called:
            calls[m.group(1)] = called.group(1)
    out = {}
    for name in own.keys() | calls.keys():
        sources = collections.Counter(computations.get(calls.get(name, ""), {}))
        if not sources and name in own:
            sources[own[name]] += 1
        out[name] = sources
    return out


def function_of(source: str) -> str:
    """``file.py:function`` of a ``file.py:function:line``."""
    return source.rsplit(":", 1)[0]


def device_events(trace_path: str, plane: str = "/device:") -> list[dict]:
    """The kernel events of the device planes (names containing ``plane``) of a trace
    (``*.trace.json.gz``, or a folder holding one)."""
    if os.path.isdir(trace_path):
        trace_path = glob.glob(os.path.join(trace_path, "**", "*.trace.json.gz"), recursive=True)[0]
    trace = json.load(gzip.open(trace_path))
    devices = {e["pid"] for e in trace["traceEvents"]
               if e.get("ph") == "M" and e.get("name") == "process_name" and plane in e["args"]["name"]}
    return [e for e in trace["traceEvents"] if e.get("ph") == "X" and e.get("pid") in devices]


def instruction_of(kernel: str, names: dict[str, str]) -> str:
    """The HLO instruction a kernel event ran: a fusion's kernel is named after it (dots as
    underscores, a ``__N`` suffix where it is split); a library kernel (cuBLAS, cuSOLVER)
    keeps its own name (inside a command buffer the event's ``hlo_op`` is the buffer)."""
    return names.get(re.sub(r"__\d+$", "", kernel), kernel)


def table(events: list[dict], text: str, env_steps: int, top: int) -> list[str]:
    """Rows of the two tables: the top instructions by device time, and time by function."""
    sources = op_sources(text)
    names = {n.replace(".", "_"): n for n in sources}
    by_op: dict[str, float] = collections.defaultdict(float)
    count: dict[str, int] = collections.defaultdict(int)
    for e in events:
        op = instruction_of(e["name"], names)
        by_op[op] += e["dur"] * 1e3          # microseconds -> ns
        count[op] += 1
    total = sum(by_op.values())
    by_function: dict[str, float] = collections.defaultdict(float)
    rows = []
    for op, ns in sorted(by_op.items(), key=lambda kv: -kv[1]):
        lines_of = sources.get(op, collections.Counter())
        functions = collections.Counter()
        for source, k in lines_of.items():
            functions[function_of(source)] += k
        by_function[functions.most_common(1)[0][0] if functions else op[:60]] += ns
        if len(rows) < top:
            where = ", ".join(f"{s} x{k}" for s, k in lines_of.most_common(3))
            rows.append((op[:70], count[op], ns / env_steps, where))
    lines = [f"device kernel time {total / env_steps:.1f} ns per env-step ({len(events):,} kernel events, "
             f"{len(by_op)} kernels)", "",
             "| kernel (HLO instruction) | launches | ns per env-step | source lines of its ops (count) |",
             "|---|---:|---:|---|"]
    lines += [f"| {op} | {n:,} | {ns:.2f} | {s} |" for op, n, ns, s in rows]
    lines += ["", "| function (of most of a kernel's ops; a library kernel by name) | ns per env-step | share |",
              "|---|---:|---:|"]
    lines += [f"| {f} | {ns / env_steps:.2f} | {ns / total:.1%} |"
              for f, ns in sorted(by_function.items(), key=lambda kv: -kv[1])[:top]]
    return lines


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--world", default="maze64")
    parser.add_argument("--batch", type=int, default=65536)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--top", type=int, default=30)
    parser.add_argument("--keep", help="folder for the trace and the compiled program's text")
    parser.add_argument("--plane", default="/device:", help="the trace's planes to sum (a CPU run: /host:CPU)")
    parser.add_argument("--saved", nargs=2, metavar=("TRACE", "HLO"),
                        help="tables of a kept trace (.trace.json.gz) and program text (.hlo.txt or .gz): no run")
    parser.add_argument("--out")
    args = parse_with_kernels(parser)
    env_steps = args.batch * args.steps
    if args.saved:
        trace, hlo = args.saved
        text = (gzip.open(hlo, "rt") if hlo.endswith(".gz") else open(hlo)).read()
        emit([f"Kernels of a kept MJX chunk trace ({trace}), {args.world}, batch {args.batch:,}, {args.steps} steps",
              ""] + table(device_events(trace, args.plane), text, env_steps, args.top), args.out)
        return
    keep = args.keep or tempfile.mkdtemp()
    os.makedirs(keep, exist_ok=True)

    world = make_world(args.world)
    config = RolloutConfig(world=args.world, steps=args.steps, chunk_steps=args.steps, full_rate=False)
    runner = MjxRollout(world, config, args.batch)
    carry = runner.initial_carry()
    kidnap = jax.numpy.asarray(runner._kidnap_schedule(0, args.steps))
    chunk = runner.chunk_fn.lower(runner.model, runner.params, runner.start, carry, runner.keys,
                                  jax.numpy.int32(0), kidnap, None, length=args.steps, full_rate=False).compile()
    text = chunk.as_text()
    with open(os.path.join(keep, "chunk.hlo.txt"), "w") as f:
        f.write(text)

    def run(carry, start):
        kidnap = jax.numpy.asarray(runner._kidnap_schedule(start, args.steps))
        carry, out = chunk(runner.model, runner.params, runner.start, carry, runner.keys, jax.numpy.int32(start),
                           kidnap, None)
        jax.block_until_ready(out)
        return carry

    carry = run(carry, 0)                  # from the paper's start (a transient); the traced chunk follows it
    with jax.profiler.trace(os.path.join(keep, "trace")):
        run(carry, args.steps)
    emit([f"Kernels of one MJX chunk, {args.world}, batch {args.batch:,}, {args.steps} steps after one chunk, "
          f"{jax.devices()[0].device_kind}, jax {jax.__version__}, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}",
          ""] + table(device_events(os.path.join(keep, "trace"), args.plane), text, env_steps, args.top), args.out)


if __name__ == "__main__":
    main()
