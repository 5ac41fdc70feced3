"""Samples -> shape: the estimators, chosen by name (``--estimator``).

    direct     each joint from its two sensors (snakesense.estimators.direct, the C core)

An estimator is made for a robot and has ``estimate(frame, out) -> Shape`` (a Frame of the
sources' assembler in, a preallocated Shape filled in place). The numpy reference pipeline
(snakesense.estimators.reference) is the independent cross-check of the tests and benchmarks;
snakesense.estimators.files runs an estimator over a whole ANGLES.csv.
"""

from __future__ import annotations

from typing import Any, Callable

from ..model import Robot
from .direct import DirectEstimator

ESTIMATORS: dict[str, Callable[[Robot], Any]] = {"direct": DirectEstimator}


def make_estimator(name: str, robot: Robot) -> Any:
    """The estimator called ``name`` (ESTIMATORS) for ``robot``; ValueError listing the names."""
    factory = ESTIMATORS.get(name)
    if factory is None:
        raise ValueError(f"unknown estimator {name!r}; available: {', '.join(sorted(ESTIMATORS))}")
    return factory(robot)


__all__ = ["ESTIMATORS", "DirectEstimator", "make_estimator"]
