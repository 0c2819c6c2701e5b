"""The pybullet simulator, split by concern so an episode's data flows one way.

``SimRobot`` (``robot.py``) implements the :class:`tactilekit.interfaces.Robot` and
:class:`~tactilekit.interfaces.Arm` contracts; its motions run on the emulated force
control of ``force_control.py``, which moves the scene (``world.py``: table, post,
object from ``objects.py``, gripper, UR5e from ``arm.py``), asks ``collision.py`` for
distances and validity and ``sensing.py`` (``TaxelSensor``) for contacts. ``scene.py``
sets up a touch: a robot in a new world and start poses facing the object. Importing
this package imports pybullet; torch is imported only when a world has an arm
(``tactilekit.kinematics``).
"""

from .robot import SimArm, SimRobot
from .sensing import SATURATION_DEPTH, SKIN_DEPTH, TaxelSensor, contact_frame
from .world import World, load_gripper

__all__ = [
    "SATURATION_DEPTH",
    "SKIN_DEPTH",
    "SimArm",
    "SimRobot",
    "TaxelSensor",
    "World",
    "contact_frame",
    "load_gripper",
]
