"""Names and codes shared by the MJCF builders and the simulator (one source of truth)."""

import numpy as np

N_RAYS = 17
RAY_ANGLES_DEG = np.linspace(-90.0, 90.0, N_RAYS)   # index 0 = right (-90), 16 = left (+90)

# Object classes and the colour reading each one gives (paper sec. 3: colour tells the
# class of the object a ray hits; all walls of a world share one class).
CLASS_NOTHING, CLASS_WALL, CLASS_OBSTACLE, CLASS_TARGET = 0, 1, 2, 3
CLASS_NAMES = ("nothing", "wall", "obstacle", "target")
COLOUR_CODE = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])

# Geom groups: rays see groups 1-3 only.
GROUP_FLOOR, GROUP_WALL, GROUP_OBSTACLE, GROUP_TARGET, GROUP_ROBOT, GROUP_MARKER = 0, 1, 2, 3, 4, 5
RAY_GEOMGROUP = np.array([0, 1, 1, 1, 0, 0], np.uint8)

# Collision filtering: the robot collides with walls and obstacles, nothing else collides.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 2
WORLD_CONTYPE, WORLD_CONAFFINITY = 2, 1

RGBA = {
    CLASS_WALL: (0.20, 0.35, 0.85, 1.0),      # blue: repulsive (paper Fig. 2)
    CLASS_OBSTACLE: (0.85, 0.25, 0.20, 1.0),  # repulsive, dynamic
    CLASS_TARGET: (0.95, 0.85, 0.10, 1.0),    # yellow: attractive
}

ROBOT = "robot"
CHASSIS = "chassis"
CENTRE_SITE = "centre"
JOINTS = ("slide_x", "slide_y", "yaw")
WHEELS = ("wheel_left", "wheel_right")
HIDDEN_Z = -10.0   # where hidden mocap bodies (blinking obstacle, captured target) wait
OBSTACLE_HALF_HEIGHT = 0.1   # obstacle boxes stand on the floor, centre at this height


def ray_site(i: int) -> str:
    return f"ray_{i:02d}"


def touch_site(i: int) -> str:
    return f"touch_{i:02d}"


def range_sensor(i: int) -> str:
    return f"range_{i:02d}"


def touch_sensor(i: int) -> str:
    return f"contact_{i:02d}"


def wall_geom(i: int) -> str:
    return f"wall_{i:03d}"


def target_body(i: int) -> str:
    return f"target_{i}"


def obstacle_body(i: int) -> str:
    return f"obstacle_{i:02d}"
