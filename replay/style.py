"""One legend for every view: colours of FSM states, message types, blobs and roles. A state
takes its task's colour (swarmlog/palette.py), as the report's figures colour the tasks."""

from __future__ import annotations

import numpy as np

from swarmlog.palette import TASK_COLOURS, TASK_OF_STATE

STATE_COLOURS = {state: TASK_COLOURS[task] for state, task in TASK_OF_STATE.items()}
ROLE_OF_STATE = {
    "dispatch": "gatherer", "explore": "gatherer", "sense": "gatherer", "recruit": "gatherer",
    "exchange": "gatherer", "deposit": "gatherer", "available": "idle", "to_exchange": "relayer",
    "relay": "relayer", "recharge": "recharge", "terminate": "done", "dead": "dead",
    "patrol": "energy robot", "serve": "energy robot", "give_energy": "energy robot",
    "refill": "energy robot", "wait_energy": "waits for energy",
}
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
FALLBACK = (255, 0, 255)


def state_palette(names: list[str]) -> np.ndarray:
    """(n_states, 4) uint8 RGBA indexed by the recording's state codes."""
    return np.array([(*STATE_COLOURS.get(n, FALLBACK), 255) for n in names], dtype=np.uint8)


def pack_rgba(rgba: np.ndarray) -> np.ndarray:
    """(k, 4) uint8 to Rerun's packed 0xRRGGBBAA uint32."""
    rgba = rgba.astype(np.uint32)
    return (rgba[:, 0] << 24) | (rgba[:, 1] << 16) | (rgba[:, 2] << 8) | rgba[:, 3]
