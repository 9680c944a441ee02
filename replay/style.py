"""One legend for every view: colours of states, message types, blobs and roles. A state takes
its task's colour (swarmlog/palette.py), as the report's figures colour the tasks; which task
a state counts as, the recording's vocabulary says."""

from __future__ import annotations

import numpy as np

from swarmlog.palette import OTHER, TASK_COLOURS

MESSAGE_COLOURS = {
    "relay_request": (255, 159, 67),
    "available_response": (160, 160, 160),
    "relay_accept": (16, 172, 132),
    "relay_release": (200, 80, 80),
    "relay_decline": (120, 40, 40),
    "data_transfer": (95, 39, 205),
    "transfer_ack": (150, 110, 230),
    "relay_confirm": (10, 120, 90),
    "relay_withdraw": (180, 120, 60),
    "energy_request": (240, 180, 40),
    "energy_offer": (232, 67, 147),
    "energy_accept": (200, 40, 120),
    "energy_release": (120, 30, 80),
}
BLOB_COLOURS = {"red": (230, 57, 70), "green": (42, 157, 143), "blue": (69, 123, 157)}
FALLBACK = OTHER


def state_palette(tasks: list[str]) -> np.ndarray:
    """(n_states, 4) uint8 RGBA indexed by the recording's state codes, from the task each
    state counts as (its vocabulary's `tasks`)."""
    return np.array([(*TASK_COLOURS.get(t, OTHER), 255) for t in tasks], dtype=np.uint8)


def pack_rgba(rgba: np.ndarray) -> np.ndarray:
    """(k, 4) uint8 to Rerun's packed 0xRRGGBBAA uint32."""
    rgba = rgba.astype(np.uint32)
    return (rgba[:, 0] << 24) | (rgba[:, 1] << 16) | (rgba[:, 2] << 8) | rgba[:, 3]
