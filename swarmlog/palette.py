"""One palette for every view: a colour per task (and so per FSM state) and per role, the same
in the report's figures (metrics/figures.py) and in the Rerun replay (replay/style.py)."""

from __future__ import annotations

# the thesis's tasks (metrics/compute.py TASKS) and the two zones of the arena
TASK_COLOURS: dict[str, tuple[int, int, int]] = {
    "gatherer": (46, 134, 222),    # explore, sense
    "relayer": (16, 172, 132),     # to_exchange, relay
    "exchange": (238, 82, 83),     # recruit, exchange
    "idle": (150, 150, 150),       # available
    "recharge": (240, 180, 40),    # recharge
    "deposition": (95, 39, 205),   # deposit
    "terminate": (87, 101, 116),
    "dead": (0, 0, 0),
    "energy": (232, 67, 147),      # patrol, serve, give_energy, refill (energy robots, Task C)
    "near half": (230, 126, 34),   # the sink side of the exchange line
    "far half": (44, 62, 80),
}
TASK_LABELS = {
    "gatherer": "gathering", "relayer": "relaying", "exchange": "exchange", "idle": "idle",
    "recharge": "recharging", "deposition": "depositing", "terminate": "terminated",
    "dead": "dead", "energy": "energy robot", "near half": "near half (sink side)",
    "far half": "far half",
}
# the two roles a deposit is made in
ROLE_COLOURS = {"gatherer": TASK_COLOURS["gatherer"], "relayer": TASK_COLOURS["relayer"]}
# FSM state -> the task it belongs to (dispatch lasts no time)
TASK_OF_STATE = {
    "dispatch": "idle", "explore": "gatherer", "sense": "gatherer", "recruit": "exchange",
    "exchange": "exchange", "available": "idle", "to_exchange": "relayer", "relay": "relayer",
    "deposit": "deposition", "recharge": "recharge", "terminate": "terminate", "dead": "dead",
    "patrol": "energy", "serve": "energy", "give_energy": "energy", "refill": "energy",
    "wait_energy": "recharge",
}


def mpl(rgb: tuple[int, int, int], alpha: float = 1.0) -> tuple[float, float, float, float]:
    """The colour as matplotlib takes it."""
    return (rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, alpha)
