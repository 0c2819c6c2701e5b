"""The pybullet simulator: world (table, object, gripper, UR5e), taxel sensing, robot.

``World`` builds the scene, ``TaxelSensor`` turns the gripper's taxels into tactile
frames against the object's SDF, and ``SimRobot`` implements the
:class:`tactilekit.interfaces.Robot` primitives on it. Importing this package imports
pybullet; torch is imported only when a world has an arm (``tactilekit.kinematics``).
"""

from .robot import SimRobot
from .sensing import SATURATION_DEPTH, SKIN_DEPTH, TaxelSensor, contact_frame
from .world import World

__all__ = ["SATURATION_DEPTH", "SKIN_DEPTH", "SimRobot", "TaxelSensor", "World", "contact_frame"]
