"""snakesense: shape sensing of hyper-redundant robots from a network of AHRS IMUs.

    >>> import snakesense
    >>> robot = snakesense.Robot(modules=4, d1_mm=25, d2_mm=25)
    >>> shape = robot.shape(euler_deg)          # (5, 3) WT901 roll, pitch, yaw in degrees
    >>> shape.joint_deg, shape.g_xyz_mm

The package follows the data path (docs/architecture.md): model (the robot), sources (samples
and the frame assembler), estimators (frames -> shape), io (files), live (pipeline, recorder,
server), sim, validate, and cli (the command line). Conventions: docs/conventions.md. File
formats: docs/formats.md.
"""

from ._version import __version__
from .io.csv import CsvError
from .model import JOINT_ORDERS, Geometry, Robot, RobotFileError, Sensor, Shape, Tool
from .sources import Frame, FrameAssembler, Sample, Source, SourceError, frames, open_source

__all__ = ["CsvError", "Frame", "FrameAssembler", "Geometry", "JOINT_ORDERS", "Robot", "RobotFileError", "Sample",
           "Sensor", "Shape", "Source", "SourceError", "Tool", "__version__", "frames", "open_source"]
