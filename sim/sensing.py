"""Proximity sensing (24 IR sensors) and radio neighbourhoods, through a k-d tree."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from swarmlog.sim import kernels


@dataclass
class Proximity:
    in_collision: np.ndarray  # any sensor > 0
    front: np.ndarray  # a sensor in the cone ahead (+-60 deg) reads > 0: driving on would hit
    angle_sum: np.ndarray  # thesis Alg. 2: sum of the angles of the sensors that read > 0
    away: np.ndarray  # heading (world frame) pointing away from the summed obstacle vector


class ProximitySensors:
    """24 IR sensors per robot (range 0.10 m) seeing other robots and walls."""

    def __init__(self, n_sensors: int, sensor_range: float, radius: float, side: float,
                 front_half_angle: float = math.pi / 3):
        self.n_sensors = n_sensors
        self.range = sensor_range
        self.radius = radius
        self.side = side
        self.front_half_angle = float(front_half_angle)

    def sense(self, pos: np.ndarray, theta: np.ndarray) -> Proximity:
        return Proximity(*kernels.proximity(pos, theta, self.radius, self.range, self.side,
                                            self.n_sensors, self.front_half_angle))


def radio_neighbours(pos: np.ndarray, comm_range: float) -> tuple[np.ndarray, np.ndarray]:
    """CSR adjacency (indptr, indices) of robots within radio range, neighbours sorted by id."""
    n = len(pos)
    if n < 2:
        return np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    pairs = cKDTree(pos).query_pairs(comm_range, output_type="ndarray")
    src = np.concatenate([pairs[:, 0], pairs[:, 1]])
    dst = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.lexsort((dst, src))
    src, dst = src[order], dst[order]
    indptr = np.searchsorted(src, np.arange(n + 1)).astype(np.int64)
    return indptr, dst.astype(np.int64)
