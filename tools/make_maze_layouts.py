"""Prints the frozen maze layouts of the shipped worlds (run once; the output is
pasted into mjcf/worlds/*.toml, which are the source of truth from then on)."""

import numpy as np

from rcnav.mjcf.mazes import expand, perfect_maze
from rcnav.mjcf.spec import RobotSpec
from rcnav.sim.controller import ControllerParams

MAZE64_SEED = 7


def symmetric29_compact() -> list[str]:
    """Two identical, left-right mirror-symmetric modules stacked; 29 rooms, no loops."""
    g = np.full((13, 11), "#")
    module = [((0, 0), (0, 1)), ((0, 3), (0, 4)), ((0, 0), (1, 0)), ((0, 4), (1, 4)),
              ((0, 2), (1, 2)), ((1, 1), (1, 2)), ((1, 2), (1, 3)), ((1, 0), (2, 0)),
              ((1, 4), (2, 4)), ((1, 1), (2, 1)), ((1, 3), (2, 3)), ((1, 2), (2, 2)),
              ((2, 0), (2, 1)), ((2, 3), (2, 4))]
    rooms = set()
    for offset in (0, 3):
        for (a, b) in module:
            a = (a[0] + offset, a[1]); b = (b[0] + offset, b[1])
            if offset == 3 and (5, 2) in (a, b):
                continue          # module B lacks its bottom-centre room: 29 rooms
            rooms |= {a, b}
            g[a[0] + b[0] + 1, a[1] + b[1] + 1] = "."
    rooms.add((3, 2))
    g[(2 + 3) + 1, 2 * 2 + 1] = "."   # A(2,2) - B(0,2)
    for (i, j) in rooms:
        g[2 * i + 1, 2 * j + 1] = "."
    assert len(rooms) == 29, len(rooms)
    return ["".join(r) for r in g]


def straight_runs(compact: list[str], min_rooms: int = 3):
    """Straight corridors of at least ``min_rooms`` connected rooms: (room a, room b)."""
    g = np.array([list(r) for r in compact])
    runs = []
    for axis in (0, 1):
        grid = g if axis == 1 else g.T
        for i in range(1, grid.shape[0], 2):
            j = 1
            while j < grid.shape[1]:
                k = j
                while k + 2 < grid.shape[1] and grid[i, k + 1] == ".":
                    k += 2
                if (k - j) // 2 + 1 >= min_rooms:
                    a, b = ((i, j), (i, k)) if axis == 1 else ((j, i), (k, i))
                    runs.append((a, b))
                j = k + 2
    return runs


def show():
    compact = perfect_maze(8, 8, MAZE64_SEED)
    print("\n".join(compact))
    print()
    print("\n".join(expand(compact)))
    print(straight_runs(compact))
    print()
    sym = symmetric29_compact()
    print("\n".join(sym))
    print("\n".join(expand(sym)))


def passages(compact, i, j) -> int:
    """Open sides of the room at compact cell (i, j)."""
    return sum(compact[i + di][j + dj] == "." for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)))


def patrol_runs(compact, count):
    """The ``count`` longest straight runs (of at least 2 rooms, sharing no room) that end in
    no dead end (a room with one passage: a patrol ending there would shut the robot in behind
    it) and have one side wall closed along the whole run: a box flush with that wall never
    stands in the mouth of a side passage (at an end, where it turns back or waits, it would
    close that passage). Each is ((room a, room b), side): side +1 is the north wall of a run
    along a row and the east wall of a run along a column, -1 the other; where both are
    closed, the sides alternate by the run's order. Ties in length go by position."""
    def rooms(a, b):
        return [(i, j) for i in range(a[0], b[0] + 1, 2) for j in range(a[1], b[1] + 1, 2)]

    def closed(a, b, side):
        along_row = a[0] == b[0]
        return all((compact[i - side][j] if along_row else compact[i][j + side]) != "."
                   for i, j in rooms(a, b))

    candidates = []
    for a, b in straight_runs(compact, min_rooms=2):
        run = rooms(a, b)
        for x in range(len(run)):
            for y in range(x + 1, len(run)):
                r0, r1 = run[x], run[y]
                sides = [s for s in (1, -1) if closed(r0, r1, s)]
                if passages(compact, *r0) >= 2 and passages(compact, *r1) >= 2 and sides:
                    candidates.append(((r0, r1), sides))
    chosen, used = [], set()
    for run, sides in sorted(candidates, key=lambda c: (-len(rooms(*c[0])), c[0])):
        if not set(rooms(*run)) & used:
            chosen.append((run, sides))
            used |= set(rooms(*run))
    assert len(chosen) >= count, len(chosen)
    chosen = sorted(chosen[:count])
    return [(run, sides[0] if len(sides) == 1 else (1 if k % 2 == 0 else -1))
            for k, (run, sides) in enumerate(chosen)]


def room_centre(i, j, n_rows, cell=0.2):
    row, col = (i // 2) * 4 + 2, (j // 2) * 4 + 2
    return round((col + 0.5) * cell, 6), round((n_rows - row - 0.5) * cell, 6)


CORRIDOR = 0.6            # m, maze64's corridors and rooms
ROBOT_DIAMETER = 2 * RobotSpec().radius                # m: 0.2
SAFE_DISTANCE = ControllerParams().safe_distance        # m: 0.12, the controller's
GAP = ROBOT_DIAMETER + 2 * SAFE_DISTANCE        # the free width beside a box: 0.44 m
BOX_HALF = 0.07           # m: a 0.14 m box flush with one wall leaves 0.46 m >= GAP


def obstacles_toml(compact, count=11, speed=0.04):
    """Patrols along the runs of ``patrol_runs``, each box flush with the run's closed side
    wall, so the free width beside it is CORRIDOR - 2 BOX_HALF >= GAP wherever it is: the
    robot can always pass it, and it never closes a side passage."""
    assert CORRIDOR - 2 * BOX_HALF >= GAP, (CORRIDOR, BOX_HALF, GAP)
    n_rows = len(expand(compact))
    offset = CORRIDOR / 2 - BOX_HALF
    out = []
    for (a, b), sign in patrol_runs(compact, count):
        p0, p1 = room_centre(*a, n_rows), room_centre(*b, n_rows)
        if a[0] == b[0]:          # along a row (x): flush with the north (+1) or south wall
            p0, p1 = (p0[0], p0[1] + sign * offset), (p1[0], p1[1] + sign * offset)
        else:                     # along a column (y): flush with the east (+1) or west wall
            p0, p1 = (p0[0] + sign * offset, p0[1]), (p1[0] + sign * offset, p1[1])
        p0, p1 = tuple(round(v, 6) for v in p0), tuple(round(v, 6) for v in p1)
        out.append(f"[[obstacles]]\nkind = \"patrol\"\np0 = [{p0[0]}, {p0[1]}]\np1 = [{p1[0]}, {p1[1]}]\n"
                   f"half_size = [{BOX_HALF}, {BOX_HALF}]\nspeed = {speed}\nclearance = 0.15\n")
    return "\n".join(out)


MAZE64_HEADER = '''name = "{name}"
paper = "{paper}"
description = """{description}"""
cell_size = 0.2
timestep = 0.02
wall_height = 0.3
layout = """
{layout}
"""

[robot]
radius = 0.1
speed = 0.2
max_turn_deg = 15.0
start_location = 0
start_heading_deg = 0.0

[sensors]
range = 1.5
noise_sigma = 0.02
'''


def world_toml(name, paper, description, layout, extra=""):
    body = MAZE64_HEADER.format(name=name, paper=paper, description=description,
                                layout="\n".join(layout))
    return "# Generated by tools/make_maze_layouts.py, then frozen: edit only with a reason in the report.\n" + body + ("\n" + extra if extra else "")


def write_all(folder="mjcf/worlds"):
    compact = perfect_maze(8, 8, MAZE64_SEED)
    maze = expand(compact)
    files = {
        "maze64": world_toml(
            "maze64", "Experiment 3 (Fig. 4, first environment)",
            "An 8 x 8 perfect maze (a random spanning tree of rooms, seed 7), tagged over its whole\n"
            "area with 64 location points, one at the centre of every room. Corridors 0.6 m wide,\n"
            "walls 0.2 m thick, 6.6 m square.", maze),
        "maze64_moving": world_toml(
            "maze64_moving", "Experiment 5 (Fig. 4, third environment)",
            "maze64 plus 11 slow obstacles (0.14 m boxes, 0.04 m/s) patrolling straight corridors\n"
            "that share no room and end in no dead end, each box flush with a side wall that has no\n"
            "opening along its patrol, so that 0.46 m stay free beside it wherever it is (the robot's\n"
            "diameter and twice its safe distance: 0.44 m) and it never closes a side passage;\n"
            "each turns back rather than move towards the robot when the robot is within its\n"
            "clearance (and waits if it cannot), so it never pushes the robot.", maze,
            obstacles_toml(compact)),
        "symmetric29": world_toml(
            "symmetric29", "Experiment 4 (Fig. 4, second environment)",
            "Two identical modules stacked, each mirror-symmetric left to right; a tree of 29 rooms\n"
            "with a location point at each room centre. Many places look alike to the sensors.",
            expand(symmetric29_compact())),
    }
    for name, text in files.items():
        with open(f"{folder}/{name}.toml", "w") as f:
            f.write(text)


if __name__ == "__main__":
    write_all()
