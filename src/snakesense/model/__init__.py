"""The robot: its description (Robot, Tool, Sensor), robot files, the results (Shape), URDF export.

Imports only the C extension (snakesense._core); every other package builds on this one.
"""

from .parts import HEADING_MODES, JOINT_ORDERS, EstimatorSettings, Geometry, RobotFileError, Sensor, Tool
from .robot import Robot, Shape

__all__ = ["EstimatorSettings", "Geometry", "HEADING_MODES", "JOINT_ORDERS", "Robot", "RobotFileError", "Sensor", "Shape",
           "Tool"]
