"""The run pipeline: sources of frames (PyBullet, analytic or saved truth through the
virtual sensors; recorded logs), the alignment session, and the loop that feeds the
sinks (logs, table, recording, summary, progress)."""

from vehiclesim.pipeline.log_config import config_from_log
from vehiclesim.pipeline.loop import drive
from vehiclesim.pipeline.run import align_log, run_filters, run_scenario

__all__ = ["align_log", "config_from_log", "drive", "run_filters", "run_scenario"]
