"""Rotating <-> fixed frame harmonic amplitudes, Eqs. (27)-(30).

P~ = c W~ + s W-,  P- = -s W~ + c W-  (c = cos h Omega t, s = sin h Omega t), and the velocities of Eqs. (29)-(30).
Arrays are (H+1, 2, 3N) = [h][cos, sin][dof], or with a leading time axis.
"""
from __future__ import annotations

import numpy as np


def _cs(H, omega, t):
    ph = np.arange(H + 1) * omega * t
    return np.cos(ph)[:, None], np.sin(ph)[:, None]


def fixed_to_rotating(W, Wd, omega: float, t: float):
    """(P, Pdot) from the Eulerian (W, Wdot) at time t (Eqs. 27-30)."""
    H = W.shape[0] - 1
    c, s = _cs(H, omega, t)
    hw = (np.arange(H + 1) * omega)[:, None]
    P = np.stack([c * W[:, 0] + s * W[:, 1], -s * W[:, 0] + c * W[:, 1]], axis=1)
    Pd = np.stack([c * Wd[:, 0] + s * Wd[:, 1] - hw * s * W[:, 0] + hw * c * W[:, 1],
                   -s * Wd[:, 0] + c * Wd[:, 1] - hw * c * W[:, 0] - hw * s * W[:, 1]], axis=1)
    return P, Pd


def rotating_to_fixed(P, Pd, omega: float, t: float):
    """(W, Wdot) from the Lagrangian (P, Pdot) at time t (the inverse of ``fixed_to_rotating``)."""
    H = P.shape[0] - 1
    c, s = _cs(H, omega, t)
    hw = (np.arange(H + 1) * omega)[:, None]
    W = np.stack([c * P[:, 0] - s * P[:, 1], s * P[:, 0] + c * P[:, 1]], axis=1)
    # Pd - Rdot W, then R^-1
    q0 = Pd[:, 0] - (-hw * s * W[:, 0] + hw * c * W[:, 1])
    q1 = Pd[:, 1] - (-hw * c * W[:, 0] - hw * s * W[:, 1])
    Wd = np.stack([c * q0 - s * q1, s * q0 + c * q1], axis=1)
    return W, Wd
