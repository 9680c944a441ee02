"""Metrics from recordings alone: per robot, per run, and group comparisons."""

from swarmlog.metrics.api import Measured, measure
from swarmlog.metrics.compare import box_plots, compare
from swarmlog.metrics.compute import RunMetrics, compute

__all__ = ["Measured", "RunMetrics", "box_plots", "compare", "compute", "measure"]
