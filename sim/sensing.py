"""Proximity sensing (24 IR sensors) and radio neighbourhoods, through a k-d tree."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass
class Proximity:
    in_collision: np.ndarray  # any sensor > 0
    front: np.ndarray  # a sensor in the cone ahead (+-60 deg) reads > 0: driving on would hit
    angle_sum: np.ndarray  # thesis Alg. 2: sum of the angles of the sensors that read > 0
    away: np.ndarray  # heading (world frame) pointing away from the summed obstacle vector


class ProximitySensors:
    def __init__(self, n_sensors: int, sensor_range: float, radius: float, side: float,
                 front_half_angle: float = math.pi / 3):
        self.n_sensors = n_sensors
        self.range = sensor_range
        self.radius = radius
        self.side = side
        step = 2 * math.pi / n_sensors
        self.angles = -math.pi + (np.arange(n_sensors) + 0.5) * step  # relative to heading
        self.front_mask = np.abs(self.angles) < front_half_angle
        self.cos = np.cos(self.angles)
        self.sin = np.sin(self.angles)
        self.step = step

    def _sensor(self, bearing: np.ndarray) -> np.ndarray:
        rel = (bearing + math.pi) % (2 * math.pi)
        return np.minimum((rel // self.step).astype(np.int64), self.n_sensors - 1)

    def sense(self, pos: np.ndarray, theta: np.ndarray) -> Proximity:
        n = len(pos)
        r, rng = self.radius, self.range
        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        if n > 1:
            pairs = cKDTree(pos).query_pairs(2 * r + rng, output_type="ndarray")
            if len(pairs):
                i, j = pairs[:, 0], pairs[:, 1]
                d = pos[j] - pos[i]
                bij = np.arctan2(d[:, 1], d[:, 0])
                rows += [i, j]
                cols += [self._sensor(bij - theta[i]), self._sensor(bij + math.pi - theta[j])]
        x, y = pos[:, 0], pos[:, 1]
        lim = r + rng
        for mask, bearing in ((x < lim, math.pi), (x > self.side - lim, 0.0),
                              (y < lim, -math.pi / 2), (y > self.side - lim, math.pi / 2)):
            idx = np.flatnonzero(mask)
            if len(idx):
                rows.append(idx)
                cols.append(self._sensor(bearing - theta[idx]))
        hit = np.zeros((n, self.n_sensors), dtype=bool)
        if rows:
            hit[np.concatenate(rows), np.concatenate(cols)] = True
        in_collision = hit.any(axis=1)
        front = (hit & self.front_mask).any(axis=1)
        angle_sum = hit @ self.angles
        sx, sy = hit @ self.cos, hit @ self.sin
        away = theta + np.arctan2(-sy, -sx)
        return Proximity(in_collision, front, angle_sum, away)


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
