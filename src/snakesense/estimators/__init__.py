"""Samples -> shape: the estimators, chosen by name (``--estimator``).

    direct     each joint from its two sensors (snakesense.estimators.direct, the C core)
    chain      all joints at once from all sensors, by weighted least squares against heading
               error and magnetic disturbance (snakesense.estimators.chain; docs/estimators.md)

An estimator is made for a robot and has ``estimate(frame, out) -> Shape`` (a Frame of the
sources' assembler in, a preallocated Shape filled in place; frames in time order),
``estimate_batch(angles, kind, threads) -> (Shape, health)`` for a whole recording and
``health``: None, or the per-frame health figures of the last ``estimate`` (the chain's
ChainHealth). The numpy reference pipeline (snakesense.estimators.reference) is the independent
cross-check of the tests and benchmarks; snakesense.estimators.files runs an estimator over a
whole ANGLES.csv.
"""

from __future__ import annotations

from typing import Any, Callable

from ..model import Robot
from .chain import ChainEstimator, ChainHealth
from .direct import DirectEstimator

ESTIMATORS: dict[str, Callable[..., Any]] = {"direct": DirectEstimator, "chain": ChainEstimator}


def make_estimator(name: str, robot: Robot, **options: Any) -> Any:
    """The estimator called ``name`` (ESTIMATORS) for ``robot``, with its options (the chain's
    keyword arguments; None values are left out); ValueError listing the names, or for options
    the estimator does not take."""
    factory = ESTIMATORS.get(name)
    if factory is None:
        raise ValueError(f"unknown estimator {name!r}; available: {', '.join(sorted(ESTIMATORS))}")
    options = {key: value for key, value in options.items() if value is not None}
    if options and factory is DirectEstimator:
        raise ValueError(f"the direct estimator has no options ({', '.join(sorted(options))}: chain only)")
    return factory(robot, **options)


__all__ = ["ESTIMATORS", "ChainEstimator", "ChainHealth", "DirectEstimator", "make_estimator"]
