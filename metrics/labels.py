"""Human names for what the tables and figures show: config keys, their values, and every
metric with its unit. One place, so that a terminal table, a figure's axis and the report say
the same thing (`strategy 0 (max energy)`, `distance per robot (m)`)."""

from __future__ import annotations

from swarmlog.levels import STRATEGY_NAMES
from swarmlog.palette import TASK_LABELS

KEY_NAMES = {"task.strategy": "strategy", "task.timeout": "timeout", "energy.level": "energy",
             "robots.count": "robots", "robots.buffer_capacity": "buffer",
             "task.multi_collect": "multi-collect", "chargers.count": "energy robots",
             "chargers.mode": "energy robot mode", "task.exchange": "exchange points",
             "recovery.enabled": "recovery", "comm.range": "radio range",
             "comm.persist": "persistence", "controller": "controller"}
AXIS_NAMES = {"task.timeout": "recruitment timeout", "energy.level": "battery capacity",
              "robots.count": "robots (N)", "task.strategy": "relayer choice"}
VALUE_NAMES = {"task.strategy": {str(k): f"{k} ({v.replace('_', ' ')})" for k, v in STRATEGY_NAMES.items()}}


def key_name(key: str) -> str:
    """A config key as the tables and figures name it (the full key when it has no name)."""
    return KEY_NAMES.get(key, key)


def value_name(key: str, value: object) -> str:
    return VALUE_NAMES.get(key, {}).get(str(value), str(value))


def axis_name(key: str) -> str:
    return AXIS_NAMES.get(key, key_name(key))


def group_name(keys: list[str], values: tuple) -> str:
    """One group of runs: `strategy 0 (max energy)`, `energy emin, robots 14`."""
    return ", ".join(f"{key_name(k)} {value_name(k, v)}" for k, v in zip(keys, values, strict=True))


_TASK = {"gatherer": "gathering", "relayer": "relaying", "exchange": "recruiting or exchanging",
         "idle": "idle (available)", "recharge": "recharging", "deposition": "depositing",
         "terminate": "terminated (parked)", "dead": "dead", "energy": "as an energy robot"}
_FIXED = {
    "distance": "distance travelled (m)",
    "near_s": "time in the near half (s)", "far_s": "time in the far half (s)",
    "frac_near": "share of the run in the near half", "frac_far": "share of the run in the far half",
    "deposits_gatherer": "units deposited as gatherer", "deposits_relayer": "units deposited as relayer",
    "deposits_total": "units deposited", "recharges": "recharges (dock visits)",
    "min_battery": "lowest battery (energy units)",
    "completion_time_s": "completion time (s)", "duration_s": "recorded duration (s)",
    "units_sensed": "units sensed", "units_deposited": "units deposited",
    "units_lost": "units lost", "dead_robots": "dead robots", "stuck_events": "stuck events",
    "stuck_per_robot_hour": "stuck events per robot-hour", "coverage": "share of cells visited",
    "messages_sent": "messages sent", "messages_delivered": "messages delivered",
    "messages_dropped": "messages dropped",
    "requests_sent": "relay requests sent", "request_reach": "share of robots a request reached",
    "applicants_per_request": "applicants per request", "requests_answered": "share of requests answered",
    "selections": "requests with a relayer selected", "accepts_delivered": "share of accepts delivered",
    "accepts_acknowledged": "share of accepts confirmed", "handoffs": "hand-offs",
    "handoffs_per_request": "hand-offs per request", "first_choice_success": "first choice handed off (share)",
    "fallbacks_tried": "fallbacks tried", "fallbacks_succeeded": "fallbacks handed off",
    "fallback_success": "fallback success (share)", "declines": "declines", "withdrawals": "withdrawals",
    "requests_unserved": "requests never handed off", "relayer_share": "relayer share of deposits",
    "n_reached": "request deliveries", "n_heard": "requests heard by a robot",
    "n_answered": "requests answered",
    "n_accept_delivered": "requests whose accept arrived", "n_confirmed": "requests confirmed",
    "applications": "applications sent", "times_selected": "times selected as relayer",
    "handoffs_as_gatherer": "hand-offs as gatherer", "handoffs_as_relayer": "hand-offs as relayer",
    "declines_sent": "declines sent", "withdrawals_sent": "withdrawals sent",
    "units_per_handoff": "units per hand-off", "units_per_deposit_gatherer": "units per gatherer deposit",
    "units_per_deposit_relayer": "units per relayer deposit", "units_recovered": "units recovered",
    "recovery_time_s": "loss to re-deposit (s)", "notice_time_s": "loss to notice (s)",
    "energy_robots": "energy robots", "energy_delivered": "energy delivered (units)",
    "energy_transfers": "energy transfers", "dock_visits_energy_robots": "dock visits of energy robots",
    "dock_visits_others": "dock visits of the other robots",
    "recharge_time_others_s": "recharge time of the other robots (s)",
    "refill_time_energy_robots_s": "refill time of energy robots (s)",
    "energy_given": "energy given (units)", "energy_received": "energy received (units)",
}


def metric_name(metric: str, scope: str = "") -> str:
    """A metric with its unit, `per robot` / `per run` added when a scope is given."""
    if metric in _FIXED:
        name = _FIXED[metric]
    elif metric.startswith("time_") and metric.endswith("_s") and metric[5:-2] in _TASK:
        name = f"time {_TASK[metric[5:-2]]} (s)"
    elif metric.startswith("frac_") and metric[5:] in _TASK:
        name = f"share of the run {_TASK[metric[5:]]}"
    else:
        name = metric.replace("_", " ")
    return f"{name}, per {scope}" if scope else name


__all__ = ["TASK_LABELS", "axis_name", "group_name", "key_name", "metric_name", "value_name"]
