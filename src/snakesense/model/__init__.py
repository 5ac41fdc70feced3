"""The robot: its description (Robot, Tool, Sensor), robot files, the results (Shape), URDF export.

Imports only the C extension (snakesense._core); every other package builds on this one.
"""

from .parts import JOINT_ORDERS, Geometry, RobotFileError, Sensor, Tool
from .robot import Robot, Shape

__all__ = ["Geometry", "JOINT_ORDERS", "Robot", "RobotFileError", "Sensor", "Shape", "Tool"]
