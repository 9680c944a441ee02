"""One palette for every view: a colour per task and per role, the same in the report's figures
(metrics/figures.py) and in the Rerun replay (replay/style.py). A state takes its task's colour:
which task a state counts as, its recording says (the controller's vocabulary)."""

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
OTHER = (255, 0, 255)  # a task no colour is given to (a controller's own)


def mpl(rgb: tuple[int, int, int], alpha: float = 1.0) -> tuple[float, float, float, float]:
    """The colour as matplotlib takes it."""
    return (rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, alpha)
