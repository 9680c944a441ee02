"""The classic response-threshold task allocation (Bonabeau, Theraulaz and Deneubourg's fixed
threshold model, which the thesis cites as the usual basis of self-organised allocation) for the
thesis's two tasks in the thesis's world.

A robot with an empty buffer that can serve s open relay requests (the stimulus, sensed locally:
the requests it has heard) takes up relaying with probability T(s) = s^2 / (s^2 + theta^2),
theta its own threshold (config [threshold]); else it goes on gathering. A robot waiting with
nothing to do answers each request it hears with the same probability. Everything else is the
thesis's: buffer, energy, dock, sink, exchange points, the relay protocol and its messages, so
the recording, the metrics, the funnel and the replay are the same.
"""

from __future__ import annotations

from dataclasses import replace

from swarmlog import SwarmlogError
from swarmlog.sim.controllers.thesis import ThesisController
from swarmlog.sim.controllers.thesis.memory import FsmParams
from swarmlog.sim.controllers.thesis.params import fsm_params
from swarmlog.sim.controllers.thesis.relay import uniform

THETA_KEY = -1  # the draw key of a robot's threshold (its relay draws use keys >= 0)


def thresholds(cfg) -> tuple[float, ...]:
    """Each robot's threshold: as listed, or mean x (1 + spread x u), u uniform in [-1, 1)
    drawn once per robot from the run's seed."""
    t = cfg.threshold
    if t.thresholds:
        return tuple(float(v) for v in t.thresholds)
    return tuple(t.mean * (1.0 + t.spread * (2.0 * uniform(cfg.run.seed, i, THETA_KEY) - 1.0))
                 for i in range(cfg.robots.count))


class ThresholdController(ThesisController):
    """The thesis controller with the relayer's choice made by response thresholds."""

    name = "threshold"

    def params(self, cfg, world) -> FsmParams:
        if cfg.threshold is None:
            raise SwarmlogError("controller 'threshold' needs a [threshold] section (mean, spread, "
                                "thresholds): see data/scenarios/threshold.toml")
        return replace(fsm_params(cfg), thresholds=thresholds(cfg))
