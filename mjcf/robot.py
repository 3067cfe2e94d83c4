"""The differential-drive robot as an MJCF model (dm_control.mjcf).

A sphere chassis on a planar base: slide x, slide y (world axes) and a yaw hinge,
so ``qpos = (x, y, heading)``. Its controls are the two wheel speeds, given to two
velocity actuators with a site transmission whose gears encode the differential
drive (``v_wheel = v_forward -/+ omega * axle / 2``). The simulator also sets the
base joint velocities from the wheel speeds before every step
(:func:`sim.kinematics.base_velocity`), so the kinematics are exact and identical in
C MuJoCo and MJX; the servos then only act against contacts.

17 rangefinder sites sit on the rim of the chassis at the height of its centre,
spread evenly from -90 (right) to +90 degrees (left) with their z axes pointing
outwards; 17 touch sites (small spheres) sit at the same positions.
"""

from __future__ import annotations

import math

from dm_control import mjcf

from . import constants as C


def make_robot(radius: float = 0.1, servo_gain: float = 50.0, rangefinders: bool = True) -> mjcf.RootElement:
    """Builds the robot model.

    Args:
      radius: chassis radius [m]; the axle length is ``2 * radius``.
      servo_gain: ``kv`` of the wheel velocity actuators.
      rangefinders: add a rangefinder sensor on each ray site (for viewers and exported
        models; the simulators cast their own rays, see ``mjcf.world.compile_model``).

    Returns:
      An ``mjcf.RootElement`` named ``robot``, to be attached to a world.
    """
    robot = mjcf.RootElement(model=C.ROBOT)
    chassis = robot.worldbody.add("body", name=C.CHASSIS, pos=(0, 0, radius))
    chassis.add("joint", name=C.JOINTS[0], type="slide", axis=(1, 0, 0), armature=0.01)
    chassis.add("joint", name=C.JOINTS[1], type="slide", axis=(0, 1, 0), armature=0.01)
    chassis.add("joint", name=C.JOINTS[2], type="hinge", axis=(0, 0, 1), armature=0.01)
    chassis.add("geom", name="shell", type="sphere", size=(radius,), rgba=(0.15, 0.15, 0.15, 1),
                group=C.GROUP_ROBOT, contype=C.ROBOT_CONTYPE, conaffinity=C.ROBOT_CONAFFINITY,
                condim=3, friction=(0.0, 0.005, 0.0001), mass=1.0)
    chassis.add("geom", name="nose", type="box", size=(radius * 0.3, radius * 0.15, radius * 0.05),
                pos=(radius * 0.75, 0, radius * 0.95), rgba=(0.9, 0.9, 0.9, 1),
                group=C.GROUP_ROBOT, contype=0, conaffinity=0, mass=0.0)
    chassis.add("site", name=C.CENTRE_SITE, pos=(0, 0, 0), size=(radius * 0.05,), group=C.GROUP_ROBOT)
    touch_radius = 0.6 * radius * 2 * math.sin(math.radians(90.0 / (C.N_RAYS - 1)))
    for i, angle in enumerate(C.RAY_ANGLES_DEG):
        a = math.radians(angle)
        rim = (radius * math.cos(a), radius * math.sin(a), 0.0)
        chassis.add("site", name=C.ray_site(i), pos=rim, size=(radius * 0.03,),
                    zaxis=(math.cos(a), math.sin(a), 0.0), group=C.GROUP_ROBOT, rgba=(1, 0, 0, 1))
        chassis.add("site", name=C.touch_site(i), type="sphere", pos=rim, size=(touch_radius,),
                    group=C.GROUP_ROBOT, rgba=(0, 1, 0, 0.3))
        if rangefinders:
            robot.sensor.add("rangefinder", name=C.range_sensor(i), site=C.ray_site(i))
    for i in range(C.N_RAYS):
        robot.sensor.add("touch", name=C.touch_sensor(i), site=C.touch_site(i))
    half_axle = radius
    for name, sign in zip(C.WHEELS, (-1.0, 1.0)):
        robot.actuator.add("velocity", name=name, site=C.CENTRE_SITE, kv=servo_gain,
                           gear=(1, 0, 0, 0, 0, sign * half_axle), ctrllimited=False)
    return robot
