"""snakesense: shape sensing of hyper-redundant robots from a network of AHRS IMUs.

    >>> import snakesense
    >>> robot = snakesense.Robot(modules=4, d1_mm=25, d2_mm=25)
    >>> shape = robot.shape(euler_deg)          # (5, 3) WT901 roll, pitch, yaw in degrees
    >>> shape.joint_deg, shape.g_xyz_mm

Conventions: docs/conventions.md. File formats: docs/formats.md.
"""

from .assembler import Frame, FrameAssembler, frames
from .csvio import CsvError
from .robot import JOINT_ORDERS, Robot, RobotFileError, Sensor, Shape, Tool
from .sources import Sample, Source, SourceError, open_source

__all__ = ["CsvError", "Frame", "FrameAssembler", "JOINT_ORDERS", "Robot", "RobotFileError", "Sample", "Sensor", "Shape",
           "Source", "SourceError", "Tool", "__version__", "frames", "open_source"]
__version__ = "0.1.0"
