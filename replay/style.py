"""One legend for every view: colours of FSM states, message types, blobs and roles."""

from __future__ import annotations

import numpy as np

STATE_COLOURS = {
    "dispatch": (200, 200, 200),
    "explore": (46, 134, 222),
    "sense": (84, 160, 255),
    "recruit": (255, 159, 67),
    "exchange": (238, 82, 83),
    "available": (160, 160, 160),
    "to_exchange": (16, 172, 132),
    "relay": (29, 209, 161),
    "deposit": (95, 39, 205),
    "recharge": (254, 202, 87),
    "terminate": (87, 101, 116),
    "dead": (0, 0, 0),
}
ROLE_OF_STATE = {
    "dispatch": "gatherer", "explore": "gatherer", "sense": "gatherer", "recruit": "gatherer",
    "exchange": "gatherer", "deposit": "gatherer", "available": "idle", "to_exchange": "relayer",
    "relay": "relayer", "recharge": "recharge", "terminate": "done", "dead": "dead",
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
