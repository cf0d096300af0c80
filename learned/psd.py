"""PSD baseline: crowd-aware velocity policy with a pedestrian map (Yao et al. 2021).

Yao, Zhang, Chen et al., "Crowd-aware robot navigation for pedestrians with multiple
collision avoidance strategies via map-based deep reinforcement learning" (IROS 2021; the
PathRL paper's "PSD" row). Its distinguishing input is a *pedestrian map*: the positions and
velocities of the perceived pedestrians rasterised in the robot frame, fed beside the
sensor map to a convolutional policy trained with PPO.

What is reproduced here
  * the pedestrian map: three channels on the costmap's grid (same 84 x 84 cells, same
    robot-frame placement as :class:`navkit.sensing.CostmapRenderer`), for the *current*
    step: occupancy (255 inside a pedestrian's disc) and the pedestrian's velocity in the
    robot frame, forward and leftward components, encoded ``128 + 127 * clip(v /
    pedestrian_speed_scale, -1, 1)`` inside the disc (0 outside);
  * the map is stacked as extra input channels beside the three sensor frames, so the same
    lean extractor (:class:`navkit.learned.networks.PathRLExtractor`) reads a (6, 84, 84)
    tensor; the relative goals and actuator state enter as for PPO;
  * training with PPO (stable-baselines3), the same curriculum and reward as the PPO
    baseline. The shipped model starts from the trained PPO baseline's weights,
    the pedestrian-map channels entering the first convolution with zero weights
    (``navkit train psd --config default``, a chain that trains PPO first), and trains on
    the dynamic stage: two from-scratch PSD runs of 60 min had not left the first stage, and the
    PPO run needed 168 min to learn the static scenes;
  * the output adapted to Ackermann steering as the PathRL paper did: (v, front-wheel angle)
    instead of (v, omega).

What is simplified
  * pedestrians are read from the simulator's agent list within sensor range (the
    original detects and tracks them from the laser); every agent kind (pedestrians and
    other robots) is drawn;
  * Yao et al.'s multi-strategy reward shaping (their pedestrian-dependent danger zones and
    the separate reward for keeping distance to pedestrians) is not reproduced: PSD uses the
    PPO baseline's reward so the comparison isolates the input;
  * one pedestrian-map frame (the current step) rather than a history.
"""

from __future__ import annotations

import math

import numpy as np

from navkit.geometry import FloatArray
from navkit.sensing import SensorConfig

PEDESTRIAN_CHANNELS = 3
"""Occupancy, forward velocity, leftward velocity."""


class PedestrianMapRenderer:
    """Rasterises agents (discs with velocities, world frame) into the robot-frame grid."""

    def __init__(self, sensor: SensorConfig, speed_scale: float = 1.5) -> None:
        n = sensor.costmap_size
        res = sensor.costmap_resolution
        self._n = n
        self._res = res
        self._row0 = n - sensor.costmap_rows_behind
        self._col0 = n // 2
        self._scale = float(speed_scale)
        self._xs = (self._row0 - np.arange(n) - 0.5) * res  # forward coordinate of each row
        self._ys = (self._col0 - np.arange(n) - 0.5) * res  # leftward coordinate of each col

    def render(
        self,
        x: float,
        y: float,
        theta: float,
        positions: FloatArray,
        velocities: FloatArray,
        radii: FloatArray,
    ) -> np.ndarray:
        """``(3, n, n)`` uint8 map for the sensor pose ``(x, y, theta)`` [m, m, rad]."""
        n = self._n
        out = np.zeros((PEDESTRIAN_CHANNELS, n, n), dtype=np.uint8)
        if len(positions) == 0:
            return out
        c, s = math.cos(theta), math.sin(theta)
        dx = positions[:, 0] - x
        dy = positions[:, 1] - y
        fwd = c * dx + s * dy
        left = -s * dx + c * dy
        vf = c * velocities[:, 0] + s * velocities[:, 1]
        vl = -s * velocities[:, 0] + c * velocities[:, 1]
        res = self._res
        for k in range(len(positions)):
            r = float(radii[k])
            # Rows whose centre lies within [fwd - r, fwd + r]; rows grow backwards.
            r_lo = max(0, math.floor(self._row0 - (fwd[k] + r) / res))
            r_hi = min(n, math.ceil(self._row0 - (fwd[k] - r) / res) + 1)
            c_lo = max(0, math.floor(self._col0 - (left[k] + r) / res))
            c_hi = min(n, math.ceil(self._col0 - (left[k] - r) / res) + 1)
            if r_lo >= r_hi or c_lo >= c_hi:
                continue
            ddx = self._xs[r_lo:r_hi, None] - fwd[k]
            ddy = self._ys[None, c_lo:c_hi] - left[k]
            inside = ddx * ddx + ddy * ddy <= r * r
            if not inside.any():
                continue
            occ = out[0, r_lo:r_hi, c_lo:c_hi]
            occ[inside] = 255
            for ch, v in ((1, vf[k]), (2, vl[k])):
                enc = round(128 + 127 * max(-1.0, min(1.0, float(v) / self._scale)))
                out[ch, r_lo:r_hi, c_lo:c_hi][inside] = enc
        return out
