"""Maze layouts: compact room grids expanded to metric cell layouts.

A *compact* maze is a grid in which rooms sit at odd (row, col) positions, the
cells between two rooms are passages ('.') or walls ('#'), and even/even cells are
always walls. :func:`expand` turns it into a layout of square cells in which each
room is ``room`` cells wide and each wall ``wall`` cells thick, with an ``L``
location point at the centre of every room. :func:`perfect_maze` draws a random
spanning tree of rooms (recursive backtracking): every room is reachable and there
are no loops, so a wall-following explorer visits every room on each tour.
(labmaze's RandomMaze always adds open areas and loops, so it cannot give this.)
"""

from __future__ import annotations

import numpy as np

from .spec import FLOOR, LOCATION, WALL


def perfect_maze(rooms_y: int, rooms_x: int, seed: int) -> list[str]:
    """A compact ``(2 rooms_y + 1) x (2 rooms_x + 1)`` maze without loops.

    Args:
      rooms_y, rooms_x: number of rooms along each axis.
      seed: seed of the numpy random state that chooses the tree.

    Returns:
      The compact grid, one string per row.
    """
    if rooms_y < 1 or rooms_x < 1:
        raise ValueError(f"rooms_y, rooms_x = {rooms_y}, {rooms_x}: both must be >= 1")
    rng = np.random.RandomState(seed)
    grid = np.full((2 * rooms_y + 1, 2 * rooms_x + 1), WALL)
    seen = np.zeros((rooms_y, rooms_x), bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    grid[1, 1] = FLOOR
    while stack:
        y, x = stack[-1]
        options = [(y + dy, x + dx) for dy, dx in ((1, 0), (-1, 0), (0, 1), (0, -1))
                   if 0 <= y + dy < rooms_y and 0 <= x + dx < rooms_x and not seen[y + dy, x + dx]]
        if not options:
            stack.pop()
            continue
        ny, nx = options[rng.randint(len(options))]
        seen[ny, nx] = True
        grid[2 * ny + 1, 2 * nx + 1] = FLOOR
        grid[y + ny + 1, x + nx + 1] = FLOOR
        stack.append((ny, nx))
    return ["".join(row) for row in grid]


def expand(compact: list[str], room: int = 3, wall: int = 1) -> list[str]:
    """Expands a compact maze: rooms and passages ``room`` cells wide, walls ``wall`` thick.

    Room centres (odd, odd compact cells that are floor) get an ``L``; ``room`` must be odd.
    """
    if room % 2 == 0 or room < 1 or wall < 1:
        raise ValueError(f"room = {room}, wall = {wall}: room must be odd and both >= 1")
    grid = np.array([list(r) for r in compact])
    sizes_y = [room if i % 2 else wall for i in range(grid.shape[0])]
    sizes_x = [room if j % 2 else wall for j in range(grid.shape[1])]
    out = np.repeat(np.repeat(grid, sizes_y, axis=0), sizes_x, axis=1)
    starts_y, starts_x = np.cumsum([0] + sizes_y[:-1]), np.cumsum([0] + sizes_x[:-1])
    for i in range(1, grid.shape[0], 2):
        for j in range(1, grid.shape[1], 2):
            if grid[i, j] == FLOOR:
                out[starts_y[i] + room // 2, starts_x[j] + room // 2] = LOCATION
    return ["".join(row) for row in out]


def labmaze_layout(height: int, width: int, seed: int, max_rooms: int = 4) -> list[str]:
    """A random maze with rooms and loops from labmaze (DeepMind's maze generator), in
    this package's layout characters ('#' wall, '.' floor); one cell per labmaze cell.
    Pass it to :func:`expand` to widen corridors, or use it as it is."""
    import labmaze

    maze = labmaze.RandomMaze(height=height, width=width, max_rooms=max_rooms, random_seed=seed,
                              spawns_per_room=0, objects_per_room=0, simplify=True)
    rows = str(maze.entity_layer).strip("\n").split("\n")
    return ["".join(WALL if ch == "*" else FLOOR for ch in row) for row in rows]


def loop_maze(rooms_y: int, rooms_x: int, seed: int, loops: int) -> list[str]:
    """A perfect maze with ``loops`` extra passages (walls between two rooms opened at
    random), so that its walls form islands: a compact grid as :func:`perfect_maze`'s."""
    grid = [list(r) for r in perfect_maze(rooms_y, rooms_x, seed)]
    walls = [(i, j) for i in range(1, 2 * rooms_y) for j in range(1, 2 * rooms_x)
             if (i + j) % 2 == 1 and grid[i][j] == WALL]
    if loops > len(walls):
        raise ValueError(f"loops = {loops}: a {rooms_y} x {rooms_x} maze has only {len(walls)} inner walls")
    for k in np.random.RandomState(seed + 1).permutation(len(walls))[:loops]:
        i, j = walls[k]
        grid[i][j] = FLOOR
    return ["".join(r) for r in grid]


# Hand-written compact mazes with loops (rooms at odd/odd cells): a ring round a block of
# walls, a figure of eight, and a grid of pillars (an open hall).
HAND_MAZES = {
    "ring": ["#########",
             "#.......#",
             "#.#####.#",
             "#.#####.#",
             "#.#####.#",
             "#.......#",
             "#########"],
    "eight": ["###########",
              "#.........#",
              "#.###.###.#",
              "#.###.###.#",
              "#.###.###.#",
              "#.........#",
              "#.###.#####",
              "#.....#####",
              "###########"],
    "pillars": ["###########",
                "#.........#",
                "#.#.#.#.#.#",
                "#.........#",
                "#.#.#.#.#.#",
                "#.........#",
                "###########"],
}


def hall(rooms_y: int, rooms_x: int) -> list[str]:
    """An open hall of ``rooms_y`` x ``rooms_x`` rooms with a one-cell pillar at every inner
    wall corner (``HAND_MAZES["pillars"]`` is ``hall(3, 5)``): a compact grid as
    :func:`perfect_maze`'s, whose pillars are all islands."""
    inner = "".join(FLOOR if j % 2 == 0 else WALL for j in range(2 * rooms_x - 1))
    rows = [WALL + (FLOOR * (2 * rooms_x - 1) if i % 2 else inner) + WALL for i in range(1, 2 * rooms_y)]
    return [WALL * (2 * rooms_x + 1)] + rows + [WALL * (2 * rooms_x + 1)]


def maze_spec(name: str, compact: list[str], start_location: int = 0):
    """A world of an expanded compact maze with maze64's dimensions (0.6 m rooms and
    passages, 0.2 m walls, a location point at every room), robot and sensors."""
    from .spec import parse_world

    return parse_world({"name": name, "cell_size": 0.2, "timestep": 0.02, "wall_height": 0.3,
                        "layout": "\n".join(expand(compact)),
                        "robot": {"radius": 0.1, "speed": 0.2, "max_turn_deg": 15.0,
                                  "start_location": start_location, "start_heading_deg": 0.0},
                        "sensors": {"range": 1.5, "noise_sigma": 0.02}}, name)


SUITE_SIZES = ((11, 11, 2), (15, 15, 3), (19, 19, 4), (23, 23, 6))   # labmaze height, width, max rooms


def suite(per_size: int = 5) -> dict:
    """Worlds nobody tuned the explorer on: labmaze layouts by seed (``per_size`` for each of
    ``SUITE_SIZES``, seeds 0, 1, ...; rooms, loops and open areas), the hand-written loop
    mazes and two random loop mazes. Name -> WorldSpec."""
    worlds = {}
    for h, w, rooms in SUITE_SIZES:
        for seed in range(per_size):
            worlds[f"labmaze{h}x{w}_s{seed}"] = maze_spec(f"labmaze{h}x{w}_s{seed}",
                                                         labmaze_layout(h, w, seed, max_rooms=rooms))
    for name, compact in HAND_MAZES.items():
        worlds[name] = maze_spec(name, compact)
    for rooms, loops in ((7, 2), (7, 6)):
        worlds[f"loops{rooms}x{rooms}_{loops}"] = maze_spec(f"loops{rooms}x{rooms}_{loops}",
                                                            loop_maze(rooms, rooms, 3, loops))
    return worlds


DEV_LABMAZE_SEEDS = (5, 6, 7, 8)        # disjoint from the suite's (0 .. per_size - 1 <= 4)


def dev_suite() -> dict:
    """Worlds for developing the explorer, apart from :func:`suite` so that the suite stays a
    set of worlds nobody tuned on: labmaze layouts of the suite's two middle sizes at seeds
    ``DEV_LABMAZE_SEEDS``, two halls of pillars of other sizes than the suite's, and two random
    loop mazes of other sizes and seeds. Name -> WorldSpec."""
    worlds = {}
    for h, w, rooms in SUITE_SIZES[1:3]:
        for seed in DEV_LABMAZE_SEEDS:
            name = f"dev_labmaze{h}x{w}_s{seed}"
            worlds[name] = maze_spec(name, labmaze_layout(h, w, seed, max_rooms=rooms))
    for ry, rx in ((4, 7), (3, 4)):
        worlds[f"dev_hall{ry}x{rx}"] = maze_spec(f"dev_hall{ry}x{rx}", hall(ry, rx))
    for rooms, seed, loops in ((6, 11, 4), (8, 5, 8)):
        name = f"dev_loops{rooms}x{rooms}_{loops}"
        worlds[name] = maze_spec(name, loop_maze(rooms, rooms, seed, loops))
    return worlds
