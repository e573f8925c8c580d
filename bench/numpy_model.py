"""A NumPy model of tb3_8x8_complex, vectorised over the instances: what a user would write in
Python instead of batchnav (bench/python_step.py compares the two; docs/PYTHON.md).

The same work per step as batchnav's: unicycle kinematics (dt 0.2 s, v_max 0.25 m/s, w_max
1 rad/s), a 10-ray 180-degree LiDAR (range 3.5 m, Gaussian noise 0.01 m) against the room's four
walls and the four bars as axis-aligned boxes (slab test per ray and box), the LiDAR collision
rule (a reading under 0.2 m), arrival within 0.2 m, reward arrive / collision / progress as the
world's defaults, an 800-step timeout, auto-reset to the start pose with a new uniform target,
and a 16-float observation (10 readings / 3.5, distance / 10.748, heading error / pi, the last
action, the target's offset / 10.748). It is a model of the same world, not a copy of
batchnav's arithmetic: its trajectories are not batchnav's.
"""

import numpy as np


def _box(cx, cy, length, thickness, vertical):
    hx, hy = (thickness / 2, length / 2) if vertical else (length / 2, thickness / 2)
    return (cx - hx, cy - hy, cx + hx, cy + hy)


def tb3_8x8_complex_boxes():
    b = []
    for at, length, t in ((4.0, 8.0, 0.2), (2.0, 2.0, 0.2)):  # the room, then the bars
        b += [_box(at, 0, length, t, True), _box(-at, 0, length, t, True),
              _box(0, at, length, t, False), _box(0, -at, length, t, False)]
    return np.array(b, dtype=np.float32)  # (boxes, 4): x0, y0, x1, y1


class Model:
    dt, v_max, w_max = 0.2, 0.25, 1.0
    rays, fov, range_max, noise = 10, np.pi, 3.5, 0.01
    collision_range, arrival_radius, max_steps = 0.2, 0.2, 800
    arrive, collision, progress = 120.0, -100.0, 500.0
    dist_norm = 10.748

    def __init__(self, world, n, seed=0):
        if world != "tb3_8x8_complex":
            raise ValueError("the NumPy model has tb3_8x8_complex only")
        self.n = n
        self.rng = np.random.default_rng(seed)
        self.boxes = tb3_8x8_complex_boxes()
        self.angles = (np.linspace(-self.fov / 2, self.fov / 2, self.rays)).astype(np.float32)
        f = np.float32
        self.x, self.y, self.yaw = np.zeros(n, f), np.zeros(n, f), np.zeros(n, f)
        self.tx, self.ty = np.zeros(n, f), np.zeros(n, f)
        self.steps = np.zeros(n, np.int32)
        self.prev_a = np.zeros((n, 2), f)
        self.new_targets(np.ones(n, bool))
        self.prev_dist = np.hypot(self.tx - self.x, self.ty - self.y)
        self.obs = np.zeros((n, 16), f)

    def new_targets(self, mask):
        k = int(mask.sum())
        t = self.rng.uniform(-3.6, 3.6, (k, 2)).astype(np.float32)
        self.tx[mask], self.ty[mask] = t[:, 0], t[:, 1]

    def scan(self):
        a = self.yaw[:, None] + self.angles[None, :]  # (n, rays)
        dx, dy = np.cos(a)[..., None], np.sin(a)[..., None]  # (n, rays, 1)
        ox, oy = self.x[:, None, None], self.y[:, None, None]
        b = self.boxes
        with np.errstate(divide="ignore", invalid="ignore"):
            t1x, t2x = (b[:, 0] - ox) / dx, (b[:, 2] - ox) / dx  # (n, rays, boxes)
            t1y, t2y = (b[:, 1] - oy) / dy, (b[:, 3] - oy) / dy
        tmin = np.maximum(np.minimum(t1x, t2x), np.minimum(t1y, t2y))
        tmax = np.minimum(np.maximum(t1x, t2x), np.maximum(t1y, t2y))
        hit = (tmax >= np.maximum(tmin, 0)) & np.isfinite(tmin)
        d = np.where(hit, np.maximum(tmin, 0), np.inf).min(axis=2)
        d = np.minimum(d, self.range_max)
        d += self.rng.normal(0, self.noise, d.shape).astype(np.float32)
        return np.clip(d, 0, self.range_max).astype(np.float32)

    def step(self, actions):
        a = np.clip(actions, [0, -1], [1, 1]).astype(np.float32)
        v, w = a[:, 0] * self.v_max, a[:, 1] * self.w_max
        self.yaw = (self.yaw + w * self.dt + np.pi) % (2 * np.pi) - np.pi
        self.x += v * np.cos(self.yaw) * self.dt
        self.y += v * np.sin(self.yaw) * self.dt
        self.steps += 1
        r = self.scan()
        dist = np.hypot(self.tx - self.x, self.ty - self.y)
        collided = r.min(axis=1) < self.collision_range
        arrived = (dist <= self.arrival_radius) & ~collided
        timeout = (self.steps >= self.max_steps) & ~collided & ~arrived
        reward = self.progress * (self.prev_dist - dist)
        reward = np.where(arrived, self.arrive, np.where(collided, self.collision, reward))
        # Auto-reset: a collision or timeout back to the start, an arrival a new target.
        back = collided | timeout
        self.x[back], self.y[back], self.yaw[back] = 0, 0, 0
        ended = back | arrived
        self.steps[ended] = 0
        self.new_targets(ended)
        dist = np.hypot(self.tx - self.x, self.ty - self.y)
        self.prev_dist = dist
        self.prev_a = a
        heading = np.arctan2(self.ty - self.y, self.tx - self.x) - self.yaw
        heading = (heading + np.pi) % (2 * np.pi) - np.pi
        o = self.obs
        o[:, :10] = r / self.range_max
        o[:, 10] = dist / self.dist_norm
        o[:, 11] = heading / np.pi
        o[:, 12:14] = a
        o[:, 14] = (self.tx - self.x) / self.dist_norm
        o[:, 15] = (self.ty - self.y) / self.dist_norm
        return o, reward.astype(np.float32), arrived | collided, timeout
