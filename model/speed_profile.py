"""A running speed that changes over a record: piecewise linear in time, with the wheel's spin and angle.

The speed v(t) (m/s) is linear between given points (t_i, v_i) and constant before the first and after the last.
The spin is Omega(t) = v(t) / R (R the rolling radius) and the wheel's angle theta(t) = theta_0 + int_0^t Omega,
exact for the piecewise-linear speed (a quadratic in each piece). A constant speed is one point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import AnalysisError


@dataclass(frozen=True)
class SpeedProfile:
    """v(t) through the points ``times`` (s, increasing) and ``speeds`` (m/s, >= 0); ``rolling_radius`` (m)."""

    times: np.ndarray
    speeds: np.ndarray
    rolling_radius: float

    def __post_init__(self):
        t = np.atleast_1d(np.asarray(self.times, float))
        v = np.atleast_1d(np.asarray(self.speeds, float))
        if t.ndim != 1 or t.shape != v.shape or len(t) == 0:
            raise AnalysisError(f"speed: expected as many times as speeds, got {t.shape} and {v.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise AnalysisError("speed: the times and speeds must be finite")
        if len(t) > 1 and np.any(np.diff(t) <= 0):
            raise AnalysisError("speed: the times must increase")
        if np.any(v < 0):
            raise AnalysisError(f"speed: expected speeds >= 0, got {v.min():g} m/s")
        if not (np.isfinite(self.rolling_radius) and self.rolling_radius > 0):
            raise AnalysisError(f"rolling_radius: expected a radius > 0 m, got {self.rolling_radius!r}")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "speeds", v)

    @classmethod
    def constant(cls, speed_m_s: float, rolling_radius: float) -> SpeedProfile:
        return cls(np.array([0.0]), np.array([float(speed_m_s)]), rolling_radius)

    @property
    def is_constant(self) -> bool:
        return bool(np.ptp(self.speeds) == 0.0)

    def speed(self, t) -> np.ndarray:
        """v(t), m/s."""
        return np.interp(np.asarray(t, float), self.times, self.speeds)

    def spin(self, t) -> np.ndarray:
        """Omega(t) = v(t) / R, rad/s."""
        return self.speed(t) / self.rolling_radius

    def distance(self, t) -> np.ndarray:
        """int_0^t v, m (negative before 0): the exact integral of the piecewise-linear speed."""
        return self._integral(np.asarray(t, float)) - self._integral(np.zeros(()))

    def angle(self, t, theta0: float = 0.0) -> np.ndarray:
        """theta(t) = theta0 + int_0^t Omega, rad."""
        return theta0 + self.distance(t) / self.rolling_radius

    def _integral(self, t: np.ndarray) -> np.ndarray:
        """int_{t_0}^t v for any t (the constant speeds continue the ends)."""
        tk, vk = self.times, self.speeds
        # the integral at the points: trapezoids (exact for the linear pieces)
        at = np.concatenate([[0.0], np.cumsum(0.5 * (vk[1:] + vk[:-1]) * np.diff(tk))])
        i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 1)
        s = t - tk[i]
        slope = np.zeros_like(vk)
        if len(tk) > 1:
            slope[:-1] = np.diff(vk) / np.diff(tk)
        before = t < tk[0]
        sl = np.where(before, 0.0, slope[i])  # before the first point and after the last: constant speed
        return at[i] + vk[i] * s + 0.5 * sl * s * s

    def band(self, t0: float, t1: float) -> tuple[float, float]:
        """(min, max) of v over [t0, t1], m/s."""
        inside = self.times[(self.times > t0) & (self.times < t1)]
        v = self.speed(np.concatenate([[t0, t1], inside]))
        return float(v.min()), float(v.max())
