"""The result of a force reconstruction: the forces with their band, the settings, and (where the true force is
known) the one-third-octave errors of the reconstruction and of the statically calibrated Qm against it."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from .reconstruction_bands import band_errors, worst_abs

GOAL_BAND_HZ = (20.0, 1000.0)  # the bands of the accuracy goal: |error| <= 1 dB


@dataclass
class ReconstructionResult:
    """time (n,) s; force, lower, upper (n, n_contacts) N; valid (n,); the settings; true force and Qm if known."""

    time: np.ndarray
    force: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    valid: np.ndarray
    speed_kmh: float
    method: str
    settings: dict
    true_force: np.ndarray | None = None
    qm: np.ndarray | None = None  # (n, n_contacts): each contact's wheel's Qm
    contacts: list = field(default_factory=list)  # per contact: band errors (with a true force)
    band_hz: tuple[float, float] = (20.0, 2000.0)
    notices: list = field(default_factory=list)
    noise: tuple | None = None  # (freq_hz (K,), density (K, n_contacts)): the propagated noise's spectral density

    @property
    def fs(self) -> float:
        return 1.0 / float(self.time[1] - self.time[0])

    @property
    def n_contacts(self) -> int:
        return self.force.shape[1]

    def compare(self) -> None:
        """Fill ``contacts`` with the band errors over the valid samples (a true force needed)."""
        if self.true_force is None:
            self.contacts = []
            return
        v = self.valid
        out = []
        for c in range(self.n_contacts):
            qm = None if self.qm is None else self.qm[v, c]
            nz = None if self.noise is None else (self.noise[0], self.noise[1][:, c])
            b = band_errors(self.true_force[v, c], self.force[v, c], self.fs, *self.band_hz, qm=qm, noise=nz)
            err = self.force[v, c] - self.true_force[v, c]
            b["contact"] = c
            b["force_rms_error_n"] = float(np.sqrt(np.mean(err**2)))
            b["true_std_n"] = float(np.std(self.true_force[v, c]))
            b["worst_error_db_20_1000_hz"] = worst_abs(b["error_db"], b["bands_hz"], *GOAL_BAND_HZ)

            if qm is not None:
                b["qm_rms_error_n"] = float(np.sqrt(np.mean((qm - self.true_force[v, c]) ** 2)))
                b["worst_qm_error_db_20_1000_hz"] = worst_abs(b["qm_error_db"], b["bands_hz"], *GOAL_BAND_HZ)
            inside = (self.true_force[v, c] >= self.lower[v, c]) & (self.true_force[v, c] <= self.upper[v, c])
            b["band_coverage"] = float(np.mean(inside))
            out.append(b)
        self.contacts = out

    def to_dict(self, series: bool = False) -> dict:
        d = {
            "method": self.method,
            "speed_kmh": self.speed_kmh,
            "n_samples": int(len(self.time)),
            "sample_rate_hz": self.fs,
            "valid_from_s": float(self.time[self.valid][0]) if self.valid.any() else None,
            "valid_to_s": float(self.time[self.valid][-1]) if self.valid.any() else None,
            "settings": self.settings,
            "force_mean_n": self.force[self.valid].mean(axis=0).tolist() if self.valid.any() else None,
            "band_halfwidth_n": (
                np.median(0.5 * (self.upper - self.lower)[self.valid], axis=0).tolist() if self.valid.any() else None
            ),
            "contacts": self.contacts,
            "notices": list(self.notices),
        }
        if series:
            d["time_s"] = self.time.tolist()
            d["force_n"] = self.force.tolist()
            d["force_lower_n"] = self.lower.tolist()
            d["force_upper_n"] = self.upper.tolist()
            if self.true_force is not None:
                d["true_force_n"] = self.true_force.tolist()
            if self.qm is not None:
                d["qm_n"] = self.qm.tolist()
        return d

    def to_json(self, path, series: bool = False) -> None:
        with open(path, "w") as f:
            json.dump(self.to_dict(series), f, indent=1)

    @property
    def speed_label(self) -> str:
        """'200 km/h', or '197.8-200 km/h (changing)' where the speed changes over the record."""
        lo, hi = self.settings.get("speed_kmh_min"), self.settings.get("speed_kmh_max")
        if lo is None or hi is None or hi - lo <= 1e-3 * hi:
            return f"{self.speed_kmh:g} km/h"
        return f"{lo:.4g}-{hi:.4g} km/h (changing)"

    def table(self) -> str:
        s = self.settings
        lines = [
            f"{self.method} at {self.speed_label}: lambda = {s.get('lambda_rel', float('nan')):.3g} (rule "
            f"{s.get('lambda_rule')}), noise {s.get('noise_per_sample', float('nan')):.3g} per channel sample, "
            f"band +-{np.median(0.5 * (self.upper - self.lower)[:, 0]) / 1e3:.3g} kN, valid "
            f"{s.get('edge_s', 0):.3g} s from each end"
            + (
                f"; kalman q = {s['kalman_q_n2_per_s']:.3g} N^2/s (rule {s.get('kalman_q_rule')})"
                if "kalman_q_n2_per_s" in s
                else ""
            )
        ]
        for b in self.contacts:
            lines.append(
                f"contact {b['contact']}: rms error {b['force_rms_error_n'] / 1e3:.3g} kN (Qm "
                f"{b.get('qm_rms_error_n', float('nan')) / 1e3:.3g} kN) of {b['true_std_n'] / 1e3:.3g} kN std; "
                f"worst band error 20 Hz - 1 kHz {_fmt(b['worst_error_db_20_1000_hz'])} dB (Qm "
                f"{_fmt(b.get('worst_qm_error_db_20_1000_hz'))} dB)"
            )
            lines.append(f"  {'f, Hz':>7} {'error dB':>9} {'Qm dB':>8} {'resid dB':>9} {'noise dB':>9}")
            none = [None] * len(b["bands_hz"])
            qe = b.get("qm_error_db", none)
            for f, e, q, r, nz in zip(b["bands_hz"], b["error_db"], qe, b["residual_db"], b.get("noise_db", none)):
                lines.append(f"  {f:7.0f} {_fmt(e):>9} {_fmt(q):>8} {_fmt(r):>9} {_fmt(nz):>9}")
        return "\n".join(lines)

    def plot(self, path) -> None:
        from flexwheel.viz.reconstruction import plot_reconstruction  # matplotlib only for a figure

        plot_reconstruction(self, path)


def _fmt(v) -> str:
    return "-" if v is None else f"{v:+.2f}"
