"""The one module that owns pymunk: robots as circle bodies, walls as static segments."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch as batch

from swarmlog.sim.kernels.motion import WALL_RADIUS

# pymunk's defaults are for pixel-sized worlds: it lets shapes overlap by 0.1 units before it
# pushes them apart, which here is more than a robot's radius (robots driven into a wall went
# through it, and through each other). 1 mm of slop, and overlaps removed within a few steps.
COLLISION_SLOP = 0.001  # m
COLLISION_BIAS = 1e-9  # fraction of an overlap left after one second
_GET = batch.BodyFields.POSITION | batch.BodyFields.ANGLE
_SET = batch.BodyFields.VELOCITY | batch.BodyFields.ANGULAR_VELOCITY


class Physics:
    """Differential-drive discs in a walled square. Single-threaded, bodies added in id order.

    The controller gives each robot a forward speed v and a turn rate w; they become the body's
    velocity for the next step and pymunk resolves the contacts. Batch buffers carry the
    static body as one extra last row.
    """

    def __init__(self, slots: np.ndarray, side: float, radius: float, dt: float,
                 substeps: int = 1, heading: float = math.pi / 2):
        self.n = len(slots)
        self.dt = dt
        self.substeps = substeps
        space = pymunk.Space(threaded=False)
        space.gravity = (0.0, 0.0)
        space.collision_slop = COLLISION_SLOP
        space.collision_bias = COLLISION_BIAS
        corners = [(0, 0), (side, 0), (side, side), (0, side)]
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
            seg = pymunk.Segment(space.static_body, a, b, WALL_RADIUS)
            seg.friction = 0.0
            seg.elasticity = 0.0
            space.add(seg)
        self.bodies = []
        for x, y in slots:
            body = pymunk.Body(1.0, math.inf)
            body.position = (float(x), float(y))
            body.angle = heading
            shape = pymunk.Circle(body, radius)
            shape.friction = 0.0
            shape.elasticity = 0.0
            space.add(body, shape)
            self.bodies.append(body)
        self.space = space
        self._get = batch.Buffer()
        self._set = batch.Buffer()
        self.velocities = np.zeros((self.n + 1, 3), dtype=np.float64)  # vx, vy, w; last row static
        self._set.set_float_buf(self.velocities.ravel())

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (N, 2) and headings (N,) after the last step, as fresh arrays."""
        self._get.clear()
        batch.get_space_bodies(self.space, _GET, self._get)
        a = np.frombuffer(self._get.float_buf(), dtype=np.float64).reshape(-1, 3)[: self.n].copy()
        return a[:, :2], a[:, 2]

    def apply_velocities(self) -> None:
        """Hand `velocities` (filled in place by the controller) to the bodies. The batch
        buffer wraps the array itself (set once in __init__), so nothing is copied here."""
        batch.set_space_bodies(self.space, _SET, self._set)

    def step(self) -> None:
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            self.space.step(h)
