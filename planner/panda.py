"""The Franka Emika Panda as the planner sees it: limits from Franka's datasheet.

pybullet_data's panda.urdf states slightly wider position limits than the real
arm (its ``<limit>`` tags); the planner uses Franka's published limits (the
URDF's ``soft_*_limit`` values), so every plan is valid on the real robot.
"""
from __future__ import annotations

import numpy as np

URDF = "franka_panda/panda.urdf"  # relative to pybullet_data.getDataPath()

ARM_JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINT_NAMES = ("panda_finger_joint1", "panda_finger_joint2")
GRASP_LINK_NAME = "panda_grasptarget"  # between the finger pads, 0.105 m below the hand

Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
V_MAX = np.array([2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100])  # rad/s
A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])  # rad/s^2
EFFORT_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])  # N m

# Franka's "ready" pose: hand above the table in front of the robot, pointing down.
HOME = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])

FINGER_OPEN = 0.04  # per finger (m); the gripper opens 0.08 m at most
FINGER_FORCE = 40.0  # N per finger when grasping

# Link pairs treated as adjacent (never checked for self-collision): links
# joined by a joint, where link8 (no geometry) joins link7 to the hand, plus the
# two fingers, which share the hand's mechanism.  Names as in the URDF.
ADJACENT_LINKS = (
    ("panda_link0", "panda_link1"),
    ("panda_link1", "panda_link2"),
    ("panda_link2", "panda_link3"),
    ("panda_link3", "panda_link4"),
    ("panda_link4", "panda_link5"),
    ("panda_link5", "panda_link6"),
    ("panda_link6", "panda_link7"),
    ("panda_link7", "panda_hand"),
    ("panda_hand", "panda_leftfinger"),
    ("panda_hand", "panda_rightfinger"),
    ("panda_leftfinger", "panda_rightfinger"),
)
