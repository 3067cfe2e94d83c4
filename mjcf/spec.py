"""World specs: a text layout plus metadata, parsed and validated into frozen dataclasses.

A world file is TOML. Its ``layout`` is a grid of characters, one per square cell
of ``cell_size`` metres:

    ``#`` wall    ``.`` floor    ``L`` floor with a location point at the cell centre
    ``S`` robot start (floor)    ``T`` target (floor, a target box at the cell centre)

World frame: x grows to the right (columns), y grows upwards (rows read bottom up);
the lower-left corner of the layout is (0, 0). The centre of the cell in row ``r``
(0 = top line of the text) and column ``c`` is ``((c + .5) s, (n_rows - r - .5) s)``.
Location points are numbered 0, 1, ... in reading order (top line first, left to
right). Every other coordinate in the file (event lines, obstacles) is in metres.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from pathlib import Path
from typing import Any
from rcnav.kinds import ObstacleKind, one_of, values
from rcnav.errors import RcnavError

WALL, FLOOR, LOCATION, START, TARGET = "#", ".", "L", "S", "T"
LAYOUT_CHARS = frozenset({WALL, FLOOR, LOCATION, START, TARGET})
MAX_CELLS = 512 * 512


class SpecError(RcnavError, ValueError):
    """A world spec that cannot be used; the message names the field and the value."""


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    radius: float = 0.1          # chassis sphere radius [m]
    speed: float = 0.2           # constant forward speed [m/s]
    max_turn_deg: float = 15.0   # steering adjustment limit per control step (paper sec. 3)
    start_heading_deg: float = 0.0
    start_location: int = -1     # start at this location point instead of an 'S' cell


@dataclasses.dataclass(frozen=True)
class SensorSpec:
    range: float = 1.5           # distance at which a reading saturates to 1 [m]
    noise_sigma: float = 0.02    # std of Gaussian noise on normalised distances


@dataclasses.dataclass(frozen=True)
class EventLine:
    """A trigger line: crossing the segment p0-p1 along ``direction`` starts event ``id``."""
    id: int
    name: str
    p0: tuple[float, float]
    p1: tuple[float, float]
    direction: tuple[float, float]
    duration: int                # label length in resampled samples


@dataclasses.dataclass(frozen=True)
class TargetSpec:
    capture_radius: float = 0.25     # robot centre to target centre [m]
    refractory_steps: int = 600      # steps a captured target stays away before it is put back
    half_size: float = 0.08


@dataclasses.dataclass(frozen=True)
class ObstacleSpec:
    """A dynamic obstacle (a mocap box).

    ``blink``: stands at ``p0``; appears and disappears after exponentially distributed
    intervals of mean ``mean_interval_steps``; never appears within ``clearance`` of the robot.
    ``patrol``: moves back and forth between ``p0`` and ``p1`` at ``speed``; one that would move
    towards the robot while the robot is within ``clearance`` of it turns back instead (and
    waits where it cannot), so it never pushes the robot (``sim.dynamics.obstacle_step``).
    """
    kind: ObstacleKind
    p0: tuple[float, float]
    p1: tuple[float, float]
    half_size: tuple[float, float]
    speed: float = 0.0
    mean_interval_steps: float = 0.0
    clearance: float = 0.15


@dataclasses.dataclass(frozen=True)
class WorldSpec:
    name: str
    description: str
    cell_size: float
    layout: tuple[str, ...]
    robot: RobotSpec
    sensors: SensorSpec
    timestep: float = 0.02
    wall_height: float = 0.3
    events: tuple[EventLine, ...] = ()
    targets: TargetSpec = TargetSpec()
    obstacles: tuple[ObstacleSpec, ...] = ()
    paper: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.layout), len(self.layout[0])

    @property
    def size(self) -> tuple[float, float]:
        rows, cols = self.shape
        return cols * self.cell_size, rows * self.cell_size

    def cell_centre(self, row: int, col: int) -> tuple[float, float]:
        rows = self.shape[0]
        return ((col + 0.5) * self.cell_size, (rows - row - 0.5) * self.cell_size)

    def cells(self, char: str) -> list[tuple[int, int]]:
        return [(r, c) for r, line in enumerate(self.layout) for c, ch in enumerate(line) if ch == char]

    @functools.cached_property        # frozen fields: computed once (asdict and eq see fields only)
    def location_points(self) -> tuple[tuple[float, float], ...]:
        return tuple(self.cell_centre(r, c) for r, c in self.cells(LOCATION))

    @functools.cached_property
    def target_points(self) -> tuple[tuple[float, float], ...]:
        return tuple(self.cell_centre(r, c) for r, c in self.cells(TARGET))

    @property
    def start_point(self) -> tuple[float, float]:
        if self.robot.start_location >= 0:
            return self.location_points[self.robot.start_location]
        return self.cell_centre(*self.cells(START)[0])

    @property
    def wall_islands(self) -> int:
        """Wall components that do not touch the border wall (8-connected cells): a world with
        islands has loops, which one side's wall tour does not cover."""
        import numpy as np
        from scipy.ndimage import label

        walls = np.array([[c == WALL for c in row] for row in self.layout])
        labels, n = label(walls, structure=np.ones((3, 3), int))
        border = set(np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))) - {0}
        return int(n - len(border))

    def is_wall(self, x: float, y: float) -> bool:
        rows, cols = self.shape
        c, r = math.floor(x / self.cell_size), rows - 1 - math.floor(y / self.cell_size)
        return not (0 <= r < rows and 0 <= c < cols) or self.layout[r][c] == WALL


# ----------------------------------------------------------------------------- parsing

def _err(where: str, field: str, value: Any, why: str) -> SpecError:
    """``where``: the world as the user knows it (``world file 'PATH'``, or ``world 'NAME'``)."""
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return SpecError(f"{where}: field {field!r} = {text}: {why}")


def _take(world: str, table: Any, prefix: str, fields: dict[str, type], required: set[str]) -> dict:
    if not isinstance(table, dict):
        raise _err(world, prefix.rstrip(".") or "<root>", table, "must be a table")
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise _err(world, prefix + unknown[0], table[unknown[0]],
                   f"unknown key (known: {', '.join(sorted(fields))})")
    missing = sorted(required - set(table))
    if missing:
        raise _err(world, prefix + missing[0], None, "missing")
    out = {}
    for key, value in table.items():
        out[key] = _typed(world, prefix + key, value, fields[key])
    return out


def _typed(world: str, field: str, value: Any, kind: Any) -> Any:
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise _err(world, field, value, "must be a finite number")
        return float(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _err(world, field, value, "must be an integer")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise _err(world, field, value, "must be a string")
        return value
    if kind == "point":
        if (not isinstance(value, list) or len(value) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                       for v in value)):
            raise _err(world, field, value, "must be a list of two finite numbers [x, y] in metres")
        return (float(value[0]), float(value[1]))
    return value  # tables and lists are checked by their own parsers


def _positive(world: str, field: str, value: float, upper: float | None = None, why: str = "") -> None:
    if not value > 0 or (upper is not None and value > upper):
        bound = "must be > 0" + (f" and <= {upper}" if upper is not None else "") + (f" ({why})" if why else "")
        raise _err(world, field, value, bound)


def _parse_layout(world: str, text: Any) -> tuple[str, ...]:
    if not isinstance(text, str):
        raise _err(world, "layout", text, "must be a multi-line string")
    lines = [line.strip() for line in text.strip("\n").splitlines()]
    lines = [line for line in lines if line]
    if len(lines) < 3:
        raise _err(world, "layout", text, "needs at least 3 rows")
    width = len(lines[0])
    for r, line in enumerate(lines):
        if len(line) != width:
            raise _err(world, f"layout[{r}]", line, f"has {len(line)} columns, row 0 has {width}")
        for c, ch in enumerate(line):
            if ch not in LAYOUT_CHARS:
                raise _err(world, f"layout[{r}][{c}]", ch,
                           f"unknown character (use {' '.join(sorted(LAYOUT_CHARS))})")
    if width < 3:
        raise _err(world, "layout", text, "needs at least 3 columns")
    if len(lines) * width > MAX_CELLS:
        raise _err(world, "layout", f"{len(lines)}x{width}", f"more than {MAX_CELLS} cells")
    rows = len(lines)
    for r, c in ([(0, c) for c in range(width)] + [(rows - 1, c) for c in range(width)]
                 + [(r, 0) for r in range(rows)] + [(r, width - 1) for r in range(rows)]):
        if lines[r][c] != WALL:
            raise _err(world, f"layout[{r}][{c}]", lines[r][c],
                       f"a gap in the border (row {r}, column {c}): the outer ring of cells must all be walls '#'")
    return tuple(lines)


def parse_world(data: dict, name: str, source: str | None = None) -> WorldSpec:
    """Builds a validated :class:`WorldSpec` from a parsed TOML table. Errors name ``source``
    (e.g. ``world file 'PATH'``), else the world's name, then the field and the value."""
    top = _take(source or f"world {name!r}", data, "", {
        "name": str, "description": str, "paper": str, "cell_size": float, "timestep": float,
        "wall_height": float, "layout": str, "robot": dict, "sensors": dict, "events": list,
        "targets": dict, "obstacles": list,
    }, {"name", "cell_size", "layout"})
    name = top.get("name", name)
    world = source or f"world {name!r}"
    _positive(world, "cell_size", top["cell_size"], 10.0)
    layout = _parse_layout(world, data["layout"])
    robot = RobotSpec(**_take(world, data.get("robot", {}), "robot.", {
        "radius": float, "speed": float, "max_turn_deg": float, "start_heading_deg": float,
        "start_location": int}, set()))
    default = "" if "radius" in data.get("robot", {}) else f"; {robot.radius} is the default"
    _positive(world, "robot.radius", robot.radius, top["cell_size"] * 1.5,
              f"1.5 x 'cell_size' = {top['cell_size']}{default}")
    _positive(world, "robot.speed", robot.speed, 5.0)
    _positive(world, "robot.max_turn_deg", robot.max_turn_deg, 90.0)
    starts = sum(line.count(START) for line in layout)
    n_locations = sum(line.count(LOCATION) for line in layout)
    if robot.start_location >= 0:
        if starts:
            raise _err(world, "robot.start_location", robot.start_location,
                       "give either an 'S' cell in the layout or robot.start_location, not both")
        if robot.start_location >= n_locations:
            valid = f"must be in 0..{n_locations - 1}" if n_locations else "the layout has no location point 'L'"
            raise _err(world, "robot.start_location", robot.start_location,
                       f"{valid} (the layout has {n_locations} location point{'s' * (n_locations != 1)} 'L', "
                       "numbered in reading order)")
    elif starts != 1:
        raise _err(world, "layout", f"{starts} 'S' cells",
                   "needs exactly one robot start 'S' (or robot.start_location)")
    sensors = SensorSpec(**_take(world, data.get("sensors", {}), "sensors.", {
        "range": float, "noise_sigma": float}, set()))
    _positive(world, "sensors.range", sensors.range, 100.0)
    if not 0 <= sensors.noise_sigma <= 1:
        raise _err(world, "sensors.noise_sigma", sensors.noise_sigma, "must be in [0, 1]")
    timestep = top.get("timestep", 0.02)
    _positive(world, "timestep", timestep, 1.0)
    if robot.speed * timestep > robot.radius:
        raise _err(world, "robot.speed", robot.speed,
                   f"moves more than the robot radius in one timestep of {timestep} s")
    wall_height = top.get("wall_height", 0.3)
    _positive(world, "wall_height", wall_height, 10.0)

    events = []
    for i, table in enumerate(_list(world, "events", data.get("events", []))):
        f = _take(world, table, f"events[{i}].", {
            "id": int, "name": str, "p0": "point", "p1": "point", "direction": "point",
            "duration": int}, {"id", "p0", "p1", "direction", "duration"})
        if not 1 <= f["id"] <= 64:
            raise _err(world, f"events[{i}].id", f["id"], "must be in 1..64 (0 means no event)")
        if f["duration"] < 1:
            raise _err(world, f"events[{i}].duration", f["duration"], "must be >= 1 resampled sample")
        if math.hypot(*f["direction"]) == 0:
            raise _err(world, f"events[{i}].direction", list(f["direction"]), "must be non-zero")
        if f["p0"] == f["p1"]:
            raise _err(world, f"events[{i}].p1", list(f["p1"]), "must differ from p0")
        events.append(EventLine(name=f.get("name", f"event {f['id']}"), **{k: v for k, v in f.items() if k != "name"}))
    ids = [e.id for e in events]
    if sorted(ids) != list(range(1, len(ids) + 1)):
        raise _err(world, "events", ids, "ids must be 1..n, each once")

    targets = TargetSpec(**_take(world, data.get("targets", {}), "targets.", {
        "capture_radius": float, "refractory_steps": int, "half_size": float}, set()))
    _positive(world, "targets.capture_radius", targets.capture_radius)
    _positive(world, "targets.half_size", targets.half_size, top["cell_size"])
    if targets.refractory_steps < 0:
        raise _err(world, "targets.refractory_steps", targets.refractory_steps, "must be >= 0")

    obstacles = []
    for i, table in enumerate(_list(world, "obstacles", data.get("obstacles", []))):
        f = _take(world, table, f"obstacles[{i}].", {
            "kind": str, "p0": "point", "p1": "point", "half_size": "point", "speed": float,
            "mean_interval_steps": float, "clearance": float}, {"kind", "p0", "half_size"})
        f.setdefault("p1", f["p0"])
        if f["kind"] not in values(ObstacleKind):
            raise _err(world, f"obstacles[{i}].kind", f["kind"], f"must be {one_of(ObstacleKind)}")
        for j, h in enumerate(f["half_size"]):
            _positive(world, f"obstacles[{i}].half_size[{j}]", h, 10.0)
        if f["kind"] == "patrol":
            _positive(world, f"obstacles[{i}].speed", f.get("speed", 0.0), robot.speed)
        else:
            _positive(world, f"obstacles[{i}].mean_interval_steps", f.get("mean_interval_steps", 0.0))
        obstacles.append(ObstacleSpec(**f))

    spec = WorldSpec(
        name=name, description=top.get("description", ""), paper=top.get("paper", ""),
        cell_size=top["cell_size"], layout=layout, robot=robot, sensors=sensors,
        timestep=timestep, wall_height=wall_height, events=tuple(events), targets=targets,
        obstacles=tuple(obstacles))
    _check_geometry(spec, world)
    return spec


def _list(world: str, field: str, value: Any) -> list:
    if not isinstance(value, list):
        raise _err(world, field, value, "must be an array of tables")
    return value


def _check_geometry(spec: WorldSpec, world: str) -> None:
    """Points that must lie on the floor do, and the robot can reach them."""
    for i, e in enumerate(spec.events):
        for key in ("p0", "p1"):
            p = getattr(e, key)
            if not (0 <= p[0] <= spec.size[0] and 0 <= p[1] <= spec.size[1]):
                raise _err(world, f"events[{i}].{key}", list(p), f"outside the world {spec.size}")
    for i, o in enumerate(spec.obstacles):
        for key in ("p0", "p1"):
            p = getattr(o, key)
            if spec.is_wall(*p):
                raise _err(world, f"obstacles[{i}].{key}", list(p), "lies in a wall or outside the world")
    problem = next(iter(unreachable(spec)), None)
    if problem is not None:
        raise _err(world, *problem)


def unreachable(spec: WorldSpec) -> list[tuple[str, Any, str]]:
    """(field, value, why) of a start the robot cannot move from, and of every location point
    whose cell the robot's centre cannot enter and every target it cannot come within the
    capture radius of, from its start, its radius counted (:mod:`rcnav.mjcf.reach`); empty
    for a sound world."""
    from .reach import reach

    rows, cols = spec.shape
    if spec.robot.start_location >= 0:
        field, value = "robot.start_location", spec.robot.start_location
        r, c = spec.cells(LOCATION)[spec.robot.start_location]
    else:
        (r, c), value = spec.cells(START)[0], START
        field = f"layout[{r}][{c}]"
    x, y = spec.start_point
    where = f"the start (row {r}, column {c}; x {x:.2f}, y {y:.2f} m)"
    if all(spec.layout[r + dr][c + dc] == WALL for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))):
        return [(field, value, f"{where} is enclosed by walls on all four sides: the robot cannot move")]
    floor = reach(spec)
    if not floor.fits(x, y):
        return [("robot.radius", spec.robot.radius, f"the robot at {where} touches a wall")]
    out = []
    # a location point is reached when the robot's centre can enter its cell; a target when
    # the robot's centre can come within the capture radius of it (what capturing it takes)
    for char, what, reached in ((LOCATION, "location point", lambda r, c, x, y: floor.enters(r, c)),
                                (TARGET, "target", lambda r, c, x, y: floor.within(x, y, spec.targets.capture_radius))):
        for i, (r, c) in enumerate(spec.cells(char)):
            x, y = spec.cell_centre(r, c)
            if not reached(r, c, x, y):
                out.append((f"layout[{r}][{c}]", char,
                            f"{what} {i} (row {r}, column {c}; x {x:.2f}, y {y:.2f} m) cannot be reached from "
                            f"the start: walled off, or behind passages narrower than the robot "
                            f"({2 * spec.robot.radius:.2f} m)"))
    return out


def spec_from_dict(d: dict) -> WorldSpec:
    """The inverse of ``dataclasses.asdict`` (after a JSON round trip, as stores keep it)."""
    pair = lambda v: tuple(float(x) for x in v)   # noqa: E731
    return WorldSpec(
        name=d["name"], description=d.get("description", ""), cell_size=float(d["cell_size"]),
        layout=tuple(d["layout"]), robot=RobotSpec(**d["robot"]), sensors=SensorSpec(**d["sensors"]),
        timestep=float(d["timestep"]), wall_height=float(d["wall_height"]),
        events=tuple(EventLine(**{**e, "p0": pair(e["p0"]), "p1": pair(e["p1"]),
                                  "direction": pair(e["direction"])}) for e in d.get("events", ())),
        targets=TargetSpec(**d["targets"]),
        obstacles=tuple(ObstacleSpec(**{**o, "p0": pair(o["p0"]), "p1": pair(o["p1"]),
                                        "half_size": pair(o["half_size"])}) for o in d.get("obstacles", ())),
        paper=d.get("paper", ""))


def load_world_file(path: str | Path) -> WorldSpec:
    """Reads and validates a world TOML file."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise SpecError(f"world file {str(path)!r}: not found") from None
    except UnicodeDecodeError as exc:
        raise SpecError(f"world file {str(path)!r}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise SpecError(f"world file {str(path)!r}: cannot be read ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"world file {str(path)!r}: not valid TOML ({exc})") from None
    return parse_world(data, path.stem, source=f"world file {str(path)!r}")
