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

# The names below are imported on first use (PEP 562), so that `import snakesense.cli` and
# `snakesense --version` do not load numpy and the C extension.
_LAZY = {"CsvError": "io.csv", "JOINT_ORDERS": "model", "Geometry": "model", "Robot": "model",
         "RobotFileError": "model", "Sensor": "model", "Shape": "model", "Tool": "model", "Frame": "sources",
         "FrameAssembler": "sources", "Sample": "sources", "Source": "sources", "SourceError": "sources",
         "frames": "sources", "open_source": "sources"}

__all__ = ["CsvError", "Frame", "FrameAssembler", "Geometry", "JOINT_ORDERS", "Robot", "RobotFileError", "Sample",
           "Sensor", "Shape", "Source", "SourceError", "Tool", "__version__", "frames", "open_source"]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'snakesense' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
