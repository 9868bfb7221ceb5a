"""The piecewise-linear speed profile (model/speed_profile.py): its angle against numerical quadrature of the spin,
the constant case against Omega t, bad input by name."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from flexwheel.model.errors import AnalysisError
from flexwheel.model.speed_profile import SpeedProfile

R = 0.46


def test_angle_is_the_integral_of_the_spin():
    """Braking 83 -> 55 m/s with a pause: theta(t) against adaptive quadrature of v(t) / R, before, inside and after
    the points (the ends continue at constant speed)."""
    p = SpeedProfile(np.array([0.2, 0.7, 0.9, 1.5]), np.array([83.3, 70.0, 70.0, 55.5]), R)
    for t in (-0.3, 0.0, 0.1, 0.45, 0.8, 1.2, 1.5, 2.0):
        ref = quad(lambda s: float(p.spin(s)), 0.0, t, points=[0.2, 0.7, 0.9, 1.5], limit=200)[0]
        assert p.angle(t) == pytest.approx(ref, rel=1e-12, abs=1e-12)
    assert p.band(0.0, 0.9) == (70.0, 83.3)
    assert p.band(0.8, 1.2) == (float(p.speed(1.2)), 70.0)
    assert not p.is_constant


def test_constant_speed_turns_at_omega():
    p = SpeedProfile.constant(83.3, R)
    t = np.linspace(-1.0, 3.0, 9)
    np.testing.assert_allclose(p.angle(t, 0.3), 0.3 + 83.3 / R * t, rtol=1e-14, atol=1e-13)
    assert p.is_constant


@pytest.mark.parametrize(
    "times, speeds, radius, field",
    [
        ([0.0, 0.0], [1.0, 2.0], R, "times must increase"),
        ([0.0], [-1.0], R, "speeds >= 0"),
        ([0.0], [1.0], 0.0, "rolling_radius"),
        ([0.0, 1.0], [1.0], R, "as many"),
    ],
)
def test_bad_input_is_refused_by_name(times, speeds, radius, field):
    with pytest.raises(AnalysisError, match=field):
        SpeedProfile(np.array(times), np.array(speeds), radius)
