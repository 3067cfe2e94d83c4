"""Builds the MJCF of a world from its spec: walls, floor, targets, obstacles and the robot.

Wall cells are merged into few boxes with dm_control's maze covering, since MJX's
cost grows with rays x geoms and with candidate contact pairs. Targets and
dynamic obstacles are mocap bodies; a hidden one waits below the floor
(``constants.HIDDEN_Z``), out of reach of rays and contacts. The MJX backend compiles
them as geoms of the world body instead (``movers="geoms"``, placed through the model's
``geom_pos``): the same geoms with the same ids, without the bodies.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
from dm_control import mjcf
from dm_control.locomotion.arenas import covering

from . import constants as C
from .robot import make_robot
from .spec import WALL, SpecError, WorldSpec


# MJX's broad-phase cull (custom numerics; C MuJoCo ignores them): each collision function
# evaluates only the 4 candidate pairs nearest by bounding sphere and emits at most 4
# contacts. The robot touches at most three walls or boxes at once. On an H100 this took
# maze64 from 5.3 to 9.9 M env-steps/s at batch 16384 (bench/results/levers-maze64-h100.md).
MJX_MAX_GEOM_PAIRS = 4
MJX_MAX_CONTACT_POINTS = 4

# The Newton solver's line-search iterations, both backends (MuJoCo's default: 50); see build_mjcf.
LS_ITERATIONS = 8

MOVERS = ("mocap", "geoms")    # how targets and dynamic obstacles are modelled (build_mjcf)


def build_mjcf(spec: WorldSpec, rangefinders: bool = True, movers: str = "mocap",
               markers: bool = True) -> mjcf.RootElement:
    """Composes the world and the robot into one MJCF model.

    ``rangefinders``: the robot's 17 rangefinder sensors (see ``compile_model``).
    ``movers``: targets and dynamic obstacles as ``"mocap"`` bodies, each with one geom at
    its origin (the exported MJCF, the C backend, the renderer), or as those ``"geoms"``
    on the world body (``sim.backend_mjx``). Geom ids and properties are the same in both.
    ``markers``: the sites that show the location points and event segments (for viewers
    and videos; nothing senses them). Without them (``sim.backend_mjx``) the robot's sites
    are the model's only ones.
    """
    if movers not in MOVERS:
        raise ValueError(f"movers = {movers!r}: must be one of {MOVERS}")

    def mover(name, pos, **geom):
        if movers == "geoms":
            root.worldbody.add("geom", name=name, pos=pos, **geom)
        else:
            root.worldbody.add("body", name=name, mocap=True, pos=pos).add("geom", name=name, **geom)

    root = mjcf.RootElement(model=spec.name)
    root.compiler.angle = "radian"
    # dm_control's ``attach`` gives the robot an empty static frame body; fused into the world
    # body, every body-tree pass has one body fewer (in MJX each is a scatter: 16 of the 54 in
    # a step). C MuJoCo's rollouts are the same to the bit (tests/test_worlds_compile.py; also
    # measured over 30,000 closed-loop steps of maze64 and maze64_moving).
    root.compiler.fusestatic = True
    root.option.timestep = spec.timestep
    root.option.integrator = "implicitfast"
    # The Newton solver's line search never needs more than 8 iterations here: C and MJX
    # rollouts with thousands of steps touching walls and boxes are the same to the bit with
    # MuJoCo's default cap of 50 (tests). MJX runs it as a scan of ls_iterations steps, for
    # every robot of a batch whenever one of them touches: the cap is its cost.
    root.option.ls_iterations = LS_ITERATIONS
    root.option.gravity = (0, 0, -9.81)
    root.custom.add("numeric", name="max_geom_pairs", data=[MJX_MAX_GEOM_PAIRS])
    root.custom.add("numeric", name="max_contact_points", data=[MJX_MAX_CONTACT_POINTS])
    root.visual.quality.shadowsize = 0
    root.visual.quality.offsamples = 0
    getattr(root.visual, "global").offwidth = 1280
    getattr(root.visual, "global").offheight = 960
    # A model without any material crashes every MJX ray: declare one (DESIGN.md, traps).
    root.asset.add("texture", name="grid", type="2d", builtin="checker", width=64, height=64,
                   rgb1=(0.92, 0.92, 0.92), rgb2=(0.85, 0.85, 0.85))
    root.asset.add("material", name="floor", texture="grid",
                   texrepeat=(spec.size[0] / (2 * spec.cell_size), spec.size[1] / (2 * spec.cell_size)))
    root.asset.add("material", name="wall", rgba=C.RGBA[C.CLASS_WALL])
    width, height = spec.size
    root.worldbody.add("light", pos=(width / 2, height / 2, 6), dir=(0, 0, -1), directional=True)
    root.worldbody.add("geom", name="floor", type="plane", size=(width / 2, height / 2, 0.1),
                       pos=(width / 2, height / 2, 0), material="floor", contype=0, conaffinity=0,
                       group=C.GROUP_FLOOR)
    for i, (x, y, hx, hy) in enumerate(wall_boxes(spec)):
        root.worldbody.add("geom", name=C.wall_geom(i), type="box",
                           size=(hx, hy, spec.wall_height / 2), pos=(x, y, spec.wall_height / 2),
                           material="wall", group=C.GROUP_WALL,
                           contype=C.WORLD_CONTYPE, conaffinity=C.WORLD_CONAFFINITY)
    h = spec.targets.half_size
    for i, (x, y) in enumerate(spec.target_points):
        mover(C.target_body(i), (x, y, h), type="box", size=(h, h, h), rgba=C.RGBA[C.CLASS_TARGET],
              group=C.GROUP_TARGET, contype=0, conaffinity=0)
    for i, o in enumerate(spec.obstacles):
        z = C.OBSTACLE_HALF_HEIGHT
        mover(C.obstacle_body(i), (*o.p0, z), type="box", size=(*o.half_size, z), rgba=C.RGBA[C.CLASS_OBSTACLE],
              group=C.GROUP_OBSTACLE, contype=C.WORLD_CONTYPE, conaffinity=C.WORLD_CONAFFINITY)
    for i, (x, y) in enumerate(spec.location_points if markers else ()):
        root.worldbody.add("site", name=f"location_{i:02d}", type="box", pos=(x, y, 0.001),
                           size=(0.03, 0.03, 0.001), rgba=(0.1, 0.6, 0.1, 1), group=C.GROUP_MARKER)
    for e in spec.events if markers else ():
        root.worldbody.add("site", name=f"event_{e.id}", type="capsule",
                           fromto=(*e.p0, 0.002, *e.p1, 0.002), size=(0.01,),
                           rgba=(0.8, 0.1, 0.8, 0.6), group=C.GROUP_MARKER)
    root.attach(make_robot(spec.robot.radius, rangefinders=rangefinders))
    x0, y0 = spec.start_point
    root.keyframe.add("key", name="start",
                      qpos=(x0, y0, math.radians(spec.robot.start_heading_deg)))
    return root


def wall_boxes(spec: WorldSpec) -> list[tuple[float, float, float, float]]:
    """Merged wall boxes as (centre x, centre y, half x, half y) in metres."""
    grid = np.array([list(line) for line in spec.layout])
    rows = grid.shape[0]
    s = spec.cell_size
    boxes = []
    for wall in covering.make_walls(grid, wall_char=WALL):
        (r0, c0), (r1, c1) = wall.start, wall.end   # end is exclusive
        boxes.append(((c0 + c1) / 2 * s, (rows - (r0 + r1) / 2) * s, (c1 - c0) / 2 * s, (r1 - r0) / 2 * s))
    return boxes


def compile_model(spec: WorldSpec, rangefinders: bool = True, movers: str = "mocap",
                  markers: bool = True) -> mujoco.MjModel:
    """Compiles the world's MJCF into an ``MjModel`` (arguments: ``build_mjcf``).

    The simulators compile it without the rangefinder sensors (``sim.world.make_world``):
    both backends read distance and hit geom from one own ray pass per step, and the
    sensors would cast every ray a second time (in MJX that was 20 % of a step).
    """
    root = build_mjcf(spec, rangefinders, movers, markers)
    try:
        return mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    except ValueError as exc:      # MuJoCo's compiler: the first line names the element
        first = "; ".join(str(exc).strip().splitlines()[:2]) or type(exc).__name__
        raise SpecError(f"world {spec.name!r}: its MJCF does not compile ({first})") from None


def to_xml(spec: WorldSpec) -> str:
    """A stand-alone MJCF document of the world (MuJoCo's viewer opens it)."""
    return build_mjcf(spec).to_xml_string()


@dataclasses.dataclass(frozen=True)
class ModelIds:
    """Ids and addresses in a compiled world model, looked up by name once."""
    robot_body: int
    chassis_geom: int
    qpos_adr: np.ndarray        # (3,) x, y, yaw
    dof_adr: np.ndarray         # (3,)
    range_adr: np.ndarray       # (17,) sensordata addresses of the rangefinders, (0,) without them
    touch_adr: np.ndarray       # (17,) sensordata addresses of the touch sensors
    wheel_act: np.ndarray       # (2,) actuator ids, left then right
    target_mocap: np.ndarray    # (n_targets,) mocap ids
    obstacle_mocap: np.ndarray  # (n_obstacles,) mocap ids
    mocap_geom: np.ndarray      # (nmocap,) the geom of each mocap body, by mocap id
    geom_class: np.ndarray      # (ngeom,) object class of each geom (constants.CLASS_*)


def mocap_geoms(model: mujoco.MjModel) -> np.ndarray:
    """The geom of each mocap body, by mocap id: each is the body's only geom, at its origin
    and unrotated, so the geom's world position is the body's ``mocap_pos``."""
    out = np.zeros(model.nmocap, np.int32)
    for b in np.nonzero(model.body_mocapid >= 0)[0]:
        g = model.body_geomadr[b]
        if model.body_geomnum[b] != 1 or np.any(model.geom_pos[g] != 0) or np.any(model.geom_quat[g] != (1, 0, 0, 0)):
            raise ValueError(f"mocap body {model.body(b).name!r}: needs exactly one geom at its origin, unrotated")
        out[model.body_mocapid[b]] = g
    return out


def model_ids(model: mujoco.MjModel) -> ModelIds:
    """Looks up the ids the simulator needs."""
    def obj(kind, name):
        i = mujoco.mj_name2id(model, kind, name)
        if i < 0:
            raise KeyError(f"model {model.names[:20]!r}... has no {kind.name} {name!r}")
        return i

    prefix = C.ROBOT + "/"
    robot_body = obj(mujoco.mjtObj.mjOBJ_BODY, prefix + C.CHASSIS)
    joints = [obj(mujoco.mjtObj.mjOBJ_JOINT, prefix + j) for j in C.JOINTS]
    sensors = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, prefix + C.range_sensor(i))
               for i in range(C.N_RAYS)]
    touches = [obj(mujoco.mjtObj.mjOBJ_SENSOR, prefix + C.touch_sensor(i)) for i in range(C.N_RAYS)]
    wheels = [obj(mujoco.mjtObj.mjOBJ_ACTUATOR, prefix + w) for w in C.WHEELS]

    def mocaps(name_of):
        out = []
        i = 0
        while (b := mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name_of(i))) >= 0:
            out.append(model.body_mocapid[b])
            i += 1
        return np.array(out, np.int32)

    geom_class = np.zeros(model.ngeom, np.int32)
    group_to_class = {C.GROUP_WALL: C.CLASS_WALL, C.GROUP_OBSTACLE: C.CLASS_OBSTACLE,
                      C.GROUP_TARGET: C.CLASS_TARGET}
    for g in range(model.ngeom):
        geom_class[g] = group_to_class.get(int(model.geom_group[g]), C.CLASS_NOTHING)
    return ModelIds(
        robot_body=robot_body,
        chassis_geom=obj(mujoco.mjtObj.mjOBJ_GEOM, prefix + "shell"),
        qpos_adr=np.array([model.jnt_qposadr[j] for j in joints], np.int32),
        dof_adr=np.array([model.jnt_dofadr[j] for j in joints], np.int32),
        range_adr=np.array([model.sensor_adr[s] for s in sensors if s >= 0], np.int32),
        touch_adr=np.array([model.sensor_adr[s] for s in touches], np.int32),
        wheel_act=np.array(wheels, np.int32),
        target_mocap=mocaps(C.target_body),
        obstacle_mocap=mocaps(C.obstacle_body),
        mocap_geom=mocap_geoms(model),
        geom_class=geom_class,
    )
