"""Where MJX's time goes for one world: env-steps/s of model variants, side by side.

Each row changes one more thing in the compiled model than the row above (the robot,
controller, rays, colours, labels and resampling are the same in all):

  sensors, no cull  the exported MJCF with its 17 rangefinder sensors and no cull
  -rangefinders     without them (the readings come from the own ray pass anyway; MJX
                    would cast every ray twice)
  +cull 4           MJX's broad-phase cull, max_geom_pairs = max_contact_points = 4
                    (the rows above keep the robot's empty attachment frame body)
  +fused frame      the frame body fused into the world body (compiler fusestatic)
  +line search 8    the Newton solver's line search capped at 8 iterations instead of
                    50 (MJX scans all of them whenever a robot of the batch touches):
                    the simulators' model (sim.world.make_world)
  +newton 1         solver iterations 1 (line search 4)
  +condim 1         frictionless robot-wall contact (1 constraint row instead of 4)

    python bench/mjx_levers.py [--world maze64] [--batches 16384] [--steps 200] [--nondeterministic] [--out FILE]
"""

from __future__ import annotations

import argparse
import os

import jax
import mujoco

from rcnav import mjcf
from rcnav.sim.params import world_params
from rcnav.sim.world import SimWorld, make_world
from results_table import emit  # noqa: E402  (bench/ is on sys.path when run as a script)
from rollout import mjx_rate, parse_with_kernels  # noqa: E402  (the same measurement as bench/rollout.py)


def variant_models(spec) -> list[tuple[str, mujoco.MjModel]]:
    root = mjcf.build_mjcf(spec, rangefinders=True)
    xml, assets = root.to_xml_string(), root.get_assets()

    def compiled(edit):
        s = mujoco.MjSpec.from_string(xml, assets)
        edit(s)
        return s.compile()

    def no_cull(s):
        s.compiler.fusestatic = False      # the robot's attachment frame stays a body
        s.option.ls_iterations = 50        # MuJoCo's default
        for numeric in list(s.numerics):
            s.delete(numeric)

    def no_range(s):
        no_cull(s)
        for sensor in list(s.sensors):
            if sensor.type == mujoco.mjtSensor.mjSENS_RANGEFINDER:
                s.delete(sensor)

    def cull(s):
        no_range(s)
        s.add_numeric(name="max_geom_pairs", data=[4])
        s.add_numeric(name="max_contact_points", data=[4])

    def fused(s):
        cull(s)
        s.compiler.fusestatic = True

    def line_search(s):
        fused(s)
        s.option.ls_iterations = mjcf.world.LS_ITERATIONS

    def newton(s):
        line_search(s)
        s.option.iterations = 1
        s.option.ls_iterations = 4

    def condim(s):
        newton(s)
        for g in s.geoms:      # a contact takes the larger condim of its two geoms: set all
            g.condim = 1

    return [(name, compiled(edit)) for name, edit in
            [("sensors, no cull", no_cull), ("-rangefinders", no_range), ("+cull 4", cull),
             ("+fused frame", fused),
             ("+line search 8", line_search), ("+newton 1", newton), ("+condim 1", condim)]]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--world", default="maze64")
    parser.add_argument("--batches", nargs="*", type=int, default=[16384])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--out")
    args = parse_with_kernels(parser)      # deterministic kernels, as rcnav generate runs
    base = make_world(args.world)
    device = jax.devices()[0].device_kind
    lines = [f"MJX env-steps/s by model variant, {args.world}, {device}, jax {jax.__version__}, "
             f"chunks of {args.steps} steps; XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}", "",
             "| variant | ngeom | batch | env-steps/s | compile s |", "|---|---:|---:|---:|---:|"]
    for name, model in variant_models(base.spec):
        ids = mjcf.model_ids(model)
        world = SimWorld(base.spec, model, ids, world_params(base.spec, ids, 100))
        for batch in args.batches:
            # the variant itself is stepped: its movers stay mocap bodies (rcnav's MJX backend
            # recompiles them as world geoms from the spec, which would drop the variant's edits)
            r, c = mjx_rate(world, args.steps, batch, movers="mocap")
            lines.append(f"| {name} | {model.ngeom} | {batch:,} | {r:,.0f} | {c:.0f} |")
            print(lines[-1], flush=True)
    emit(lines, args.out)


if __name__ == "__main__":
    main()
