"""Live: the pipeline (source -> assembler -> calibration -> estimator -> outputs), the run's
recorder, the HTTP/WebSocket server with the viewer's static files, and a live run wiring them.

    from snakesense.live import live
    run = live(robot, "can:socketcan:can0", record="run1", seconds=60)
"""

from .pipeline import DEFAULT_RATE_HZ, Pipeline, PipelineStats, Result, Window
from .recorder import Recorder
from .session import LiveRun, live, pipeline_status

__all__ = ["DEFAULT_RATE_HZ", "LiveRun", "Pipeline", "PipelineStats", "Recorder", "Result", "Window", "live",
           "pipeline_status"]
