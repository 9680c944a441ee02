"""The two timelines every replayed entity is logged on."""

from __future__ import annotations

import numpy as np
import rerun as rr


def times(ticks: np.ndarray, dt: float) -> list:
    return [rr.TimeColumn("tick", sequence=ticks),
            rr.TimeColumn("sim_time", duration=ticks.astype(np.float64) * dt)]
