"""The one module that owns pymunk: robots as circle bodies, walls as static segments."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch as batch
from pymunk._chipmunk import ffi, lib  # pymunk's own C library, which its batch module calls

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

    Every tick makes the same three calls of pymunk's C library that `pymunk.batch` and
    `Space.step` make (cpSpaceEachBody with the batch module's get and set iterators, and
    cpSpaceStep), with their arguments built once here: the Python around them (a new
    pmBatchedData and an iterator address per call, the Space's bookkeeping for shapes added
    or removed during a step, which never happens here) cost more than the calls at N = 20.
    pymunk is pinned (pyproject.toml); a test in tests/test_sim.py holds this to the batch API.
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
        # one read through the batch API sizes the get buffer: later reads refill it from row 0
        # and never grow it (the bodies are fixed), so a view of it stays valid
        batch.get_space_bodies(space, _GET, self._get)
        self._rows = np.frombuffer(self._get.float_buf(), dtype=np.float64).reshape(-1, 3)[: self.n]
        self._cp = space._space
        self._get_fn = ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched")
        self._set_fn = ffi.addressof(lib, "pmSpaceBodySetIteratorFuncBatched")
        self._get_data = self._batched(_GET, self._get)
        self._set_data = self._batched(_SET, self._set)

    @staticmethod
    def _batched(fields: batch.BodyFields, buffers: batch.Buffer):
        """The pmBatchedData that batch.get/set_space_bodies build per call, built once."""
        data = ffi.new("pmBatchedData *")
        data.fields = fields.value
        data.floatArray = buffers._float_arr
        data.intArray = buffers._int_arr
        return data

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (N, 2) and headings (N,) after the last step, as fresh arrays."""
        self._get._float_arr.num = 0  # Buffer.clear()
        lib.cpSpaceEachBody(self._cp, self._get_fn, self._get_data)
        a = self._rows.copy()
        return a[:, :2], a[:, 2]

    def apply_velocities(self) -> None:
        """Hand `velocities` (filled in place by the controller) to the bodies. The batch
        buffer wraps the array itself (set once in __init__), so nothing is copied here."""
        floats = self._set._float_arr
        floats.num = 0  # set_space_bodies reads from the start, then restores the count
        lib.cpSpaceEachBody(self._cp, self._set_fn, self._set_data)
        floats.num = self.velocities.size

    def step(self) -> None:
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            lib.cpSpaceStep(self._cp, h)
