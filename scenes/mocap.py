"""A motion-capture sensor model: how the robot measures the human hand velocity ``v_h``.

The paper measures the hand with an Xsens suit (IMU-based MoCap). What the controller gets is
not the simulator's exact body velocity but samples at the MoCap rate (Xsens streams at about
60 Hz), possibly late and noisy. :class:`MocapSensor` reproduces that: it samples the hand
position every ``1 / rate_hz`` seconds, delays it by ``latency_s``, adds white position noise,
differentiates successive samples to a velocity and holds both between samples (zero-order
hold), which is what a 500 Hz controller reading a 60 Hz stream sees.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

__all__ = ["MocapParams", "MocapSensor"]


@dataclasses.dataclass(frozen=True)
class MocapParams:
    """Parameters of the MoCap measurement of the human hand.

    Attributes:
        rate_hz: Sample rate of the MoCap stream [Hz]; Xsens MVN streams at 60 Hz.
        latency_s: Transport delay from motion to measurement [s].
        noise_m: Standard deviation of white position noise per axis [m].
        velocity_filter_s: Time constant of a first-order low-pass on the differentiated
            velocity [s]; 0 disables it.
        seed: Seed of the noise generator (reproducible runs).
    """

    rate_hz: float = 60.0
    latency_s: float = 0.0
    noise_m: float = 0.0
    velocity_filter_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 2000.0):
            raise ValueError(f"mocap rate_hz must be in [1, 2000] Hz, got {self.rate_hz!r}")
        if not (math.isfinite(self.latency_s) and 0.0 <= self.latency_s <= 1.0):
            raise ValueError(f"mocap latency_s must be in [0, 1] s, got {self.latency_s!r}")
        if not (math.isfinite(self.noise_m) and 0.0 <= self.noise_m <= 0.05):
            raise ValueError(f"mocap noise_m must be in [0, 0.05] m, got {self.noise_m!r}")
        if not (math.isfinite(self.velocity_filter_s) and 0.0 <= self.velocity_filter_s <= 1.0):
            raise ValueError(
                f"mocap velocity_filter_s must be in [0, 1] s, got {self.velocity_filter_s!r}"
            )


class MocapSensor:
    """Samples a position at the MoCap rate and returns the measured position and velocity.

    Call :meth:`update` every control period with the true hand position; it returns the
    latest measurement (held between MoCap samples).
    """

    def __init__(self, params: MocapParams | None = None) -> None:
        self.params = params or MocapParams()
        self.reset(np.zeros(3))

    def reset(self, p_world_hand: np.ndarray, t_s: float = 0.0) -> None:
        """Start measuring from rest at ``p_world_hand`` [m], Shape (3,), at time ``t_s`` [s].

        The noise generator restarts from its seed: a reset session measures like a new one.
        """
        self._rng = np.random.default_rng(self.params.seed)
        p = np.asarray(p_world_hand, dtype=float).copy()
        self._history: collections.deque[tuple[float, np.ndarray]] = collections.deque()
        self._next_sample_t = t_s
        self._last_sample_t: float | None = None
        self._last_p = p.copy()
        self.p_measured = p
        self.v_measured = np.zeros(3)

    def set_params(self, params: MocapParams) -> None:
        """Change rate, latency, noise or filter at runtime; the measurement stays continuous."""
        self.params = params

    def update(self, t_s: float, p_world_hand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Feed the true hand position at time ``t_s``; get the measured one.

        Args:
            t_s: Simulation time [s].
            p_world_hand: True hand position [m], Shape (3,).

        Returns:
            ``(p_measured [m], v_measured [m/s])``, each Shape (3,), held between samples.
        """
        prm = self.params
        self._history.append((t_s, np.array(p_world_hand, dtype=float)))
        if t_s + 1e-12 < self._next_sample_t:
            return self.p_measured, self.v_measured
        # The sample taken now reports where the hand was latency_s ago.
        t_seen = t_s - prm.latency_s
        while len(self._history) > 1 and self._history[1][0] <= t_seen + 1e-12:
            self._history.popleft()
        p = self._history[0][1].copy()
        if prm.noise_m > 0.0:
            p += self._rng.normal(0.0, prm.noise_m, size=3)
        if self._last_sample_t is None:
            v = np.zeros(3)
        else:
            v = (p - self._last_p) / max(t_s - self._last_sample_t, 1e-9)
        if prm.velocity_filter_s > 0.0 and self._last_sample_t is not None:
            a = 1.0 - math.exp(-(t_s - self._last_sample_t) / prm.velocity_filter_s)
            v = self.v_measured + a * (v - self.v_measured)
        self._last_sample_t = t_s
        self._last_p = p
        self.p_measured = p
        self.v_measured = v
        self._next_sample_t += 1.0 / prm.rate_hz
        if self._next_sample_t <= t_s:  # after a rate change or a long pause
            self._next_sample_t = t_s + 1.0 / prm.rate_hz
        return self.p_measured, self.v_measured
