"""Proximity sensing: 24 IR sensors a robot, sensed in the compiled steering pass
(kernels/motion.py `steer`, through `proximity`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Proximity:
    in_collision: np.ndarray  # any sensor > 0
    front: np.ndarray  # a sensor in the cone ahead (+-60 deg) reads > 0: driving on would hit
    angle_sum: np.ndarray  # thesis Alg. 2: sum of the angles of the sensors that read > 0
    away: np.ndarray  # heading (world frame) pointing away from the summed obstacle vector


class ProximitySensors:
    """24 IR sensors per robot (range 0.10 m) seeing other robots and walls: their geometry,
    which the engine hands to the steering pass every tick."""

    def __init__(self, n_sensors: int, sensor_range: float, radius: float, side: float,
                 front_half_angle: float = math.pi / 3):
        self.n_sensors = n_sensors
        self.range = sensor_range
        self.radius = radius
        self.side = side
        self.front_half_angle = float(front_half_angle)
