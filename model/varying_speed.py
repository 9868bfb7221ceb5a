"""The bridge signals of the instrumented wheelset under prescribed vertical contact forces at a changing speed, in
the time domain.

**Force.** ``ForceSignal``: at each contact a static part plus a sum of cosines, exact at any t, so the true force is
known at every sample; ``ForceSignal.random`` draws a seeded band-limited one (random phases, a given one-sided
spectrum shape on the lines k / T of the record between f_lo and f_hi).

**Wheelset.** The 16-gauge bridge passes harmonic 1 alone up to h = 10 (``instrumentation.bridge_layout``), so the
dynamics are harmonic 1 of the wheelset the settings describe (``reconstruction.wheelset_for`` at each spin:
suspended and pre-stressed at that spin by default), reduced and condensed as in ``reduction`` (the non-rotating
modes below f_max + Omega / 2 pi plus the quasi-static residual of the contact forces and the gauge functionals) on
ONE basis, built at the top spin of the table, so that the coordinates z mean the same at every speed. The damping
is the settings': the suspension's dampers on the fixed-frame velocity, Rayleigh alpha M + beta K_0 on the rotating
body's material velocity (``damping_frame = "lagrangian"``); a loss factor has no time-domain form and is refused.
The operators K, C, B (the motion), Eg, Gg (the fixed-frame gauge amplitudes [e~, e-] = Eg z + Gg Q) and the static
gauge response are tabulated on a uniform grid of spins covering the profile and linearly interpolated at the
current spin Omega(t) (``OperatorTable``; its convergence in the spacing is tested).

**Motion.** For the dynamic force q = Q - Q_static,

    z'' + C(Omega(t)) z' + K(Omega(t)) z = B(Omega(t)) q(t),

integrated by scipy's ``solve_ivp`` (DOP853, rtol 1e-10 by default, the samples by its dense output) from rest at
the static state (or, ``start="steady"``, on the steady vibration under the force at the starting spin: at a
constant speed the record then holds no start transient).

Neglected: the terms of the angular acceleration. With theta(t) = int Omega, a material point's acceleration in the
fixed-frame amplitudes gains Omega-dot J W (the Euler, tangential term) beside the gyroscopic 2 Omega J W' and the
centrifugal Omega^2 terms that the operators at Omega(t) hold; against the stiffness it is Omega-dot / omega_mode^2:
braking at 1 m/s^2 on a 0.43 m wheel gives Omega-dot = 2.3 rad/s^2, 6e-6 of omega^2 of the first flexible modes
near 100 Hz (9e-4 of the rigid modes on the suspension near 8 Hz, which the bridges hardly see). The static state
follows the spin quasi-statically: its rate dz_s/dOmega Omega-dot is not an input to the dynamics (z_s moves by
3e-5 of itself from 200 to 180 km/h on the test wheelset).

Absolute tolerances: rtol times the largest coordinate's steady response amplitude under the force's lines.

**Static part.** The strain of the static force is the reduced model's static response at the current spin; on the
suspension the rotating body's damping is left out of it, as for the reconstruction's static line
(``reconstruction``, "The static line on the suspension": on a track the axle boxes are preloaded and the rigid
lift on the springs carries no strain); on the clamps it stays in, as there.

**Gauges and bridges.** The fixed-frame harmonic-1 amplitudes [e~, e-] of each gauge are turned to the rotating
frame at the wheel's angle theta(t) = ``profile.angle(t, theta0)`` (Eqs. 27-28 with h Omega t -> theta) and into the
bridge channels by the code the runs use (``instrumentation.bridge_channels``: the layout's gauge angles and
signs, harmonic 1 filled, the others zero), one bridge a wheel at the geometry's first gauge points (as
``flexwheel reconstruct`` takes them for a measurement). So d = e^{-i theta} (S1 - i S2) = beta_1 (e~ - i e-).

``write_h5`` writes the record as a measured file for ``flexwheel reconstruct`` (``scenarios.reconstruct
.read_signals``), with the running speed as a channel.

Not modelled: the harmonics the 16-gauge bridge passes above h = 10 (11, 13, ...), lateral forces, the track (the
forces are prescribed), measurement noise (``flexwheel reconstruct --noise-rms`` adds it).
"""

from __future__ import annotations

import bisect
import json
import math
import time
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from .errors import AnalysisError
from .instrumentation import bridge_channels, bridge_layout
from .reconstruction import TransferSettings, check_layout, wheelset_for
from .reduction import reduce_wheelset
from .response import contact_force
from .speed_profile import SpeedProfile

TWO_PI = 2.0 * np.pi
KMH = 1.0 / 3.6
PASSED_H = 10  # harmonics a bridge is checked against: the 16-gauge layout passes h = 11 next
DEFAULT_SPIN_STEP = 2.0  # rad/s between the table's spins (test_grid_convergence)
DEFAULT_RTOL = 1e-10
STARTS = ("rest", "steady")


# -- the force ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ForceSignal:
    """Q_c(t) = static_c + sum_j amplitude_cj cos(2 pi freq_hz_cj t + phase_cj), N; arrays (n_c,) and (n_c, m)."""

    static: np.ndarray
    freq_hz: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray

    def __post_init__(self):
        s = np.atleast_1d(np.asarray(self.static, float))
        arr = [np.asarray(getattr(self, k), float) for k in ("freq_hz", "amplitude", "phase")]
        arr = [a.reshape(len(s), -1) if a.size or len(s) == 0 else np.zeros((len(s), 0)) for a in arr]
        if s.ndim != 1 or len(s) == 0:
            raise AnalysisError(f"force static: expected one static force a contact, got shape {s.shape}")
        for name, a in zip(("freq_hz", "amplitude", "phase"), arr):
            if a.shape != arr[0].shape:
                raise AnalysisError(f"force {name}: shape {a.shape} differs from freq_hz's {arr[0].shape}")
            if not np.all(np.isfinite(a)):
                raise AnalysisError(f"force {name}: must be finite")
        if not np.all(np.isfinite(s)):
            raise AnalysisError("force static: must be finite")
        if np.any(arr[0] <= 0):
            raise AnalysisError(f"force freq_hz: expected frequencies > 0 Hz, got {arr[0].min():g}")
        object.__setattr__(self, "static", s)
        for k, a in zip(("freq_hz", "amplitude", "phase"), arr):
            object.__setattr__(self, k, a)

    @classmethod
    def tones(cls, static, tones) -> ForceSignal:
        """static (n_c,); tones: per contact a list of (amplitude N, frequency Hz, phase rad)."""
        static = np.atleast_1d(np.asarray(static, float))
        if len(tones) != len(static):
            raise AnalysisError(f"force tones: {len(tones)} lists of tones for {len(static)} contacts")
        m = max((len(t) for t in tones), default=0)
        f, a, p = np.ones((len(static), m)), np.zeros((len(static), m)), np.zeros((len(static), m))
        for c, tc in enumerate(tones):
            for j, (amp, fr, ph) in enumerate(tc):
                a[c, j], f[c, j], p[c, j] = amp, fr, ph
        return cls(static, f, a, p)

    @classmethod
    def random(
        cls, static, rms, f_lo_hz: float, f_hi_hz: float, duration_s: float, seed: int = 0, shape=None
    ) -> ForceSignal:
        """A band-limited random force: on the lines k / T (T = duration_s) with f_lo <= k / T <= f_hi, amplitudes
        sqrt(S(f_k)) (S the one-sided spectrum shape, a callable of f in Hz; default flat) scaled to the dynamic rms
        ``rms`` (n_c,) of each contact, phases uniform from ``numpy.random.default_rng(seed)``."""
        static = np.atleast_1d(np.asarray(static, float))
        rms = np.broadcast_to(np.asarray(rms, float), static.shape)
        if not (np.isfinite(duration_s) and duration_s > 0):
            raise AnalysisError(f"force duration_s: expected a record length > 0 s, got {duration_s!r}")
        if not (np.isfinite(f_lo_hz) and np.isfinite(f_hi_hz) and 0 < f_lo_hz <= f_hi_hz):
            raise AnalysisError(f"force f_lo_hz: need 0 < f_lo <= f_hi, got {f_lo_hz!r} and {f_hi_hz!r}")
        if not np.all(np.isfinite(rms) & (rms >= 0)):
            raise AnalysisError(f"force rms: expected finite values >= 0 N, got {rms!r}")
        k = np.arange(int(np.ceil(f_lo_hz * duration_s - 1e-9)), int(np.floor(f_hi_hz * duration_s + 1e-9)) + 1)
        f = k / duration_s
        f = f[f > 0]
        if len(f) == 0:
            raise AnalysisError(f"force f_hi_hz: no line k / {duration_s:g} s between {f_lo_hz:g} and {f_hi_hz:g} Hz")
        S = np.ones_like(f) if shape is None else np.asarray([float(shape(x)) for x in f])
        if not np.all(np.isfinite(S) & (S >= 0)) or S.sum() <= 0:
            raise AnalysisError("force shape: the spectrum shape must be finite, >= 0 and not all zero")
        unit = np.sqrt(S / (0.5 * S.sum()))  # sum a^2 / 2 = 1
        rng = np.random.default_rng(seed)
        nc = len(static)
        phase = rng.uniform(-np.pi, np.pi, (nc, len(f)))
        return cls(static, np.tile(f, (nc, 1)), rms[:, None] * unit[None, :], phase)

    @property
    def n_contacts(self) -> int:
        return len(self.static)

    @property
    def f_max_hz(self) -> float:
        """The highest frequency with a non-zero amplitude (0 for a static force)."""
        on = self.amplitude != 0
        return float(self.freq_hz[on].max()) if on.any() else 0.0

    def dynamic(self, t) -> np.ndarray:
        """q(t) = Q(t) - static, (n, n_c) for t (n,), (n_c,) for a scalar t."""
        t = np.asarray(t, float)
        w = TWO_PI * self.freq_hz
        if t.ndim == 0:
            return np.sum(self.amplitude * np.cos(w * t + self.phase), axis=1)
        out = np.empty((len(t), self.n_contacts))
        for c in range(self.n_contacts):
            out[:, c] = np.cos(np.outer(t, w[c]) + self.phase[c]) @ self.amplitude[c]
        return out

    def __call__(self, t) -> np.ndarray:
        """Q(t), (n, n_c) or (n_c,)."""
        return self.static + self.dynamic(t)

    def to_dict(self) -> dict:
        return {k: np.asarray(getattr(self, k)).tolist() for k in ("static", "freq_hz", "amplitude", "phase")}


# -- the operators on a grid of spins -----------------------------------------------------------------------
def spin_grid(lo: float, hi: float, step: float = DEFAULT_SPIN_STEP) -> np.ndarray:
    """Uniform spins from lo to hi (rad/s) no further apart than ``step``; one spin where lo == hi."""
    if not (np.isfinite(step) and step > 0):
        raise AnalysisError(f"spin_step: expected a spin spacing > 0 rad/s, got {step!r}")
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo <= hi):
        raise AnalysisError(f"spins: need 0 <= lo <= hi, got {lo!r} and {hi!r}")
    if hi - lo <= 1e-12 * max(hi, 1.0):
        return np.array([float(hi)])
    return np.linspace(lo, hi, int(np.ceil((hi - lo) / step - 1e-9)) + 1)


@dataclass
class OperatorTable:
    """Harmonic 1's reduced operators at the spins (m,) (rad/s, uniform), all on one basis (built at the last)."""

    spins: np.ndarray
    K: np.ndarray  # (m, nz, nz)
    C: np.ndarray  # (m, nz, nz)
    B: np.ndarray  # (m, nz, nc)
    Eg: np.ndarray  # (m, ng, 2, nz) fixed-frame gauge amplitudes [e~, e-] per z
    Gg: np.ndarray  # (m, ng, 2, nc) and per contact force (the residual)
    static: np.ndarray  # (m, ng, 2, nc) the static gauge amplitudes per static contact force
    gauge_points: np.ndarray
    fmax_hz: float
    n_modes: int
    settings: TransferSettings
    growth: np.ndarray  # (m,) the largest real part of the motion's eigenvalues at each spin, 1/s
    build_s: float = 0.0

    @property
    def n_z(self) -> int:
        return self.K.shape[1]

    @property
    def n_contacts(self) -> int:
        return self.B.shape[2]

    def locate(self, omega):
        """(i, w): the interval i of the grid and the weight of its upper end for spins omega (array or scalar)."""
        s = self.spins
        if len(s) == 1:
            o = np.asarray(omega, float)
            return np.zeros(o.shape, int), np.zeros(o.shape)
        x = (np.asarray(omega, float) - s[0]) / (s[1] - s[0])
        i = np.clip(np.floor(x).astype(int), 0, len(s) - 2)
        return i, x - i

    def at(self, name: str, omega):
        """The operator ``name`` linearly interpolated at spins omega: (..., operator shape)."""
        a = getattr(self, name)
        i, w = self.locate(omega)
        if len(self.spins) == 1:
            return np.broadcast_to(a[0], np.shape(omega) + a.shape[1:])
        w = np.asarray(w)[(...,) + (None,) * (a.ndim - 1)]
        return (1.0 - w) * a[i] + w * a[i + 1]

    def covers(self, lo: float, hi: float) -> bool:
        tol = 1e-9 * max(self.spins[-1], 1.0)
        return bool(lo >= self.spins[0] - tol and hi <= self.spins[-1] + tol)


def gauge_points_of(geometry) -> np.ndarray:
    """One bridge a wheel: the geometry's first n_contacts gauge points (as ``flexwheel reconstruct`` takes them)."""
    nc = len(geometry.contacts)
    if len(geometry.gauges) < nc:
        raise AnalysisError(f"geometry: {len(geometry.gauges)} gauge point(s) for {nc} bridges (one a wheel)")
    return np.asarray(geometry.gauges[:nc], float)


def _part(model, settings: TransferSettings, omega: float, gauge_points, fmax_hz: float, bases, damped: bool, cache):
    ws = wheelset_for(model, settings, omega)
    m = ws.model
    cvec = np.column_stack([contact_force(m, c) for c in range(len(m.geometry.contacts))])
    alpha, beta = (settings.rayleigh or (0.0, 0.0)) if damped else (0.0, 0.0)
    red = reduce_wheelset(
        m,
        omega,
        [1],
        fmax_hz,
        contact_vectors=cvec,
        gauge_points=gauge_points,
        suspension_damping=ws.damping if ws.damping.nnz else None,
        alpha=alpha,
        beta=beta,
        damping_frame="lagrangian",
        cache=cache,
        bases=bases,
    )
    return red.parts[0]


def operator_table(
    model, settings: TransferSettings, spins, gauge_points=None, fmax_hz: float = 2000.0, cache=None
) -> OperatorTable:
    """The operators of harmonic 1 at the uniform ``spins`` (rad/s) on the basis of the top spin (module docstring).

    Refuses a wheelset whose motion grows at some spin (the rotating body's damping drives a supercritical mode
    when the fixed frame's damping is too weak for it)."""
    settings.check()
    if settings.loss_factor:
        raise AnalysisError("loss_factor: the time domain takes Rayleigh damping only; give loss factor 0")
    spins = np.atleast_1d(np.asarray(spins, float))
    if spins.ndim != 1 or len(spins) == 0 or not np.all(np.isfinite(spins)) or spins.min() < 0:
        raise AnalysisError(f"spins: expected finite spins >= 0 rad/s, got {spins!r}")
    if len(spins) > 1 and np.ptp(np.diff(spins)) > 1e-9 * spins[-1] or np.any(np.diff(spins) <= 0):
        raise AnalysisError("spins: expected increasing, uniformly spaced spins")
    if not (np.isfinite(fmax_hz) and fmax_hz > 0):
        raise AnalysisError(f"fmax_hz: expected a cut-off > 0 Hz, got {fmax_hz!r}")
    gp = gauge_points_of(model.geometry) if gauge_points is None else np.asarray(gauge_points, float).reshape(-1, 2)
    start = time.perf_counter()
    body_static = settings.support != "suspended"  # the reconstruction's static line (module docstring)
    with threadpool_limits(1):
        top = _part(model, settings, float(spins[-1]), gp, fmax_hz, None, True, cache)
        bases = {1: top.basis}
        rows = {k: [] for k in ("K", "C", "B", "Eg", "Gg", "static", "growth")}
        for s in spins:
            p = top if s == spins[-1] else _part(model, settings, float(s), gp, fmax_hz, bases, True, cache)
            ps = (
                p
                if body_static or not settings.rayleigh
                else _part(model, settings, float(s), gp, fmax_hz, bases, False, cache)
            )
            zs = np.linalg.solve(ps.K, ps.B)
            rows["static"].append(np.einsum("gjz,zc->gjc", ps.Eg, zs) + ps.Gg)
            nz = p.n_z
            A = np.block([[np.zeros((nz, nz)), np.eye(nz)], [-p.K, -p.C]])
            rows["growth"].append(float(np.linalg.eigvals(A).real.max()))
            for k in ("K", "C", "B", "Eg", "Gg"):
                rows[k].append(getattr(p, k))
    growth = np.array(rows["growth"])
    if growth.max() > 0:
        j = int(np.argmax(growth))
        raise AnalysisError(
            f"rayleigh: the wheelset's motion grows at {spins[j] * model.geometry.rolling_radius / KMH:.4g} km/h "
            f"(rate {growth[j]:.3g} 1/s): the rotating body's damping {settings.rayleigh} drives a mode below the "
            "spin that the fixed frame's damping does not hold; lower alpha"
        )
    return OperatorTable(
        spins,
        *(np.array(rows[k]) for k in ("K", "C", "B", "Eg", "Gg", "static")),
        gauge_points=gp,
        fmax_hz=float(fmax_hz),
        n_modes=int(top.n_modes),
        settings=settings,
        growth=growth,
        build_s=time.perf_counter() - start,
    )


# -- the record -----------------------------------------------------------------------------------------------
@dataclass
class VaryingSpeedRecord:
    """Bridge channels S1, S2 (n, n_bridges) at the times t (n,) s, the true contact forces Q (n, n_c) N, the speed
    (n,) m/s and the wheel's angle theta (n,) rad (theta(0) = theta0), with what made them."""

    t: np.ndarray
    S1: np.ndarray
    S2: np.ndarray
    Q: np.ndarray
    speed: np.ndarray
    theta: np.ndarray
    theta0: float
    settings: TransferSettings
    gauge_amplitudes: np.ndarray  # (n, n_bridges, 2) fixed-frame [e~, e-] of harmonic 1
    gauge_points: np.ndarray
    contact_points: np.ndarray
    layout: int
    beta1: complex
    force: ForceSignal
    profile: SpeedProfile
    info: dict = field(default_factory=dict)

    @property
    def sample_rate_hz(self) -> float:
        return 1.0 / float(self.t[1] - self.t[0])

    def demodulated(self) -> np.ndarray:
        """d = e^{-i theta(t)} (S1 - i S2), (n, n_bridges): beta_1 (e~ - i e-) of each bridge's gauge."""
        return np.exp(-1j * self.theta)[:, None] * (self.S1 - 1j * self.S2)


def _check_record(model, profile, force, duration_s, sample_rate_hz, fmax_hz, settings):
    if settings.loss_factor:
        raise AnalysisError("loss_factor: the time domain takes Rayleigh damping only; give loss factor 0")
    if not isinstance(profile, SpeedProfile):
        raise AnalysisError(f"profile: expected a SpeedProfile, got {type(profile).__name__}")
    R = model.geometry.rolling_radius
    if R is None or abs(profile.rolling_radius - R) > 1e-12 * R:
        raise AnalysisError(f"profile rolling_radius: {profile.rolling_radius!r} m differs from the geometry's {R!r} m")
    nc = len(model.geometry.contacts)
    if force.n_contacts != nc:
        raise AnalysisError(f"force: {force.n_contacts} contact force(s) for the geometry's {nc} contacts")
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise AnalysisError(f"duration_s: expected a record length > 0 s, got {duration_s!r}")
    if not (np.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise AnalysisError(f"sample_rate_hz: expected a rate > 0 Hz, got {sample_rate_hz!r}")
    if int(round(duration_s * sample_rate_hz)) < 16:
        raise AnalysisError(f"duration_s: {duration_s:g} s at {sample_rate_hz:g} Hz gives fewer than 16 samples")
    if not (np.isfinite(fmax_hz) and fmax_hz > force.f_max_hz):
        raise AnalysisError(
            f"fmax_hz: the reduction's cut-off {fmax_hz!r} Hz must lie above the force's top {force.f_max_hz:g} Hz"
        )
    lo, hi = profile.band(0.0, duration_s)
    need = 2.0 * (force.f_max_hz + hi / R / TWO_PI)
    if sample_rate_hz < need * (1 - 1e-9):
        raise AnalysisError(
            f"sample_rate_hz: {sample_rate_hz:g} Hz is too low for the force up to {force.f_max_hz:g} Hz at "
            f"{hi / KMH:.4g} km/h: the channels carry it shifted by the spin, {hi / R / TWO_PI:.4g} Hz; "
            f"need >= {need:.6g} Hz"
        )
    if hi <= 0:
        raise AnalysisError("profile: the wheelset does not turn (speed 0 over the record)")
    return lo / R, hi / R


def simulate(
    model,
    profile: SpeedProfile,
    force: ForceSignal,
    duration_s: float,
    sample_rate_hz: float,
    settings: TransferSettings | None = None,
    *,
    fmax_hz: float | None = None,
    spin_step: float = DEFAULT_SPIN_STEP,
    theta0: float = 0.0,
    layout: int = 16,
    rtol: float = DEFAULT_RTOL,
    start: str = "rest",
    table: OperatorTable | None = None,
    cache=None,
) -> VaryingSpeedRecord:
    """The bridge channels of the wheelset (``model``, consistent mass as assembled; ``settings`` say how it is held,
    pre-stressed and damped, default ``TransferSettings()``: suspended, pre-stressed, no damping but the dampers)
    running at ``profile`` under the contact forces ``force``, sampled at ``sample_rate_hz`` over ``duration_s``.

    fmax_hz: the reduction's cut-off (default twice the force's top frequency, at least 1 kHz); spin_step: the
    table's spin spacing (rad/s); theta0: the wheel's angle at t = 0 (channel 1's reference, rad); table: operators
    built before (``operator_table``, e.g. shared by several records), which must cover the profile's spins; start:
    "rest" (the static state, the dynamic force switched on at t = 0) or "steady" (the steady vibration under the
    force at the starting spin: at a constant speed the record is then the steady state throughout, with the
    force's lines on k / T a periodic record)."""
    settings = settings or TransferSettings()
    settings.check()
    if fmax_hz is None:
        fmax_hz = table.fmax_hz if table is not None else max(2.0 * force.f_max_hz, 1000.0)
    lo, hi = _check_record(model, profile, force, duration_s, sample_rate_hz, fmax_hz, settings)
    if not np.isfinite(theta0):
        raise AnalysisError(f"theta0: expected a finite angle (rad), got {theta0!r}")
    if start not in STARTS:
        raise AnalysisError(f"start: expected one of {', '.join(STARTS)}, got {start!r}")
    if not (np.isfinite(rtol) and 0 < rtol < 1e-3):
        raise AnalysisError(f"rtol: expected a relative tolerance in (0, 1e-3), got {rtol!r}")
    lay = bridge_layout(layout)
    check_layout(lay, PASSED_H)
    if table is None:
        table = operator_table(model, settings, spin_grid(lo, hi, spin_step), None, fmax_hz, cache)
    elif not table.covers(lo, hi):
        R = model.geometry.rolling_radius
        raise AnalysisError(
            f"profile: its speeds {lo * R / KMH:.4g} .. {hi * R / KMH:.4g} km/h lie outside the table's "
            f"{table.spins[0] * R / KMH:.4g} .. {table.spins[-1] * R / KMH:.4g} km/h"
        )
    elif table.settings != settings:
        raise AnalysisError("table: it was built for other settings than the record's")
    n = int(round(duration_s * sample_rate_hz))
    t = np.arange(n) / sample_rate_hz
    clock = time.perf_counter()
    with threadpool_limits(1):
        z, nfev = _integrate(table, profile, force, t, rtol, start)
        amps = _gauge_amplitudes(table, profile, force, t, z)
    wall = time.perf_counter() - clock
    theta = profile.angle(t, theta0)
    S1, S2 = _channels(amps, theta, lay)
    return VaryingSpeedRecord(
        t=t,
        S1=S1,
        S2=S2,
        Q=force(t),
        speed=profile.speed(t),
        theta=theta,
        theta0=float(theta0),
        settings=settings,
        gauge_amplitudes=amps,
        gauge_points=table.gauge_points,
        contact_points=np.asarray(model.geometry.contacts, float),
        layout=int(layout),
        beta1=complex(lay.harmonic_factor(1)),
        force=force,
        profile=profile,
        info={
            "n_coordinates": table.n_z,
            "n_modes": table.n_modes,
            "fmax_hz": table.fmax_hz,
            "spins": table.spins.tolist(),
            "rhs_evaluations": int(nfev),
            "integration_s": wall,
            "table_s": table.build_s,
            "rtol": rtol,
            "start": start,
        },
    )


def _integrate(table: OperatorTable, profile: SpeedProfile, force: ForceSignal, t: np.ndarray, rtol: float, start: str):
    """z at the samples (n, nz) of z'' + C z' + K z = B q from rest (module docstring), and the rhs evaluations."""
    from scipy.integrate import solve_ivp

    nz = table.n_z
    L = np.concatenate([-table.K, -table.C, table.B], axis=2)  # (m, nz, 2 nz + nc): z'' = L [z; z'; q]
    if not force.amplitude.any():  # a static force: the dynamic part is zero
        return np.zeros((len(t), nz)), 0
    # absolute tolerances: rtol times the largest coordinate's steady response amplitude summed over the force's
    # lines (at both ends of the table), and its rate (measured: the signals within 1e-9 of their dynamic amplitude
    # at rtol 1e-10; a tolerance per coordinate cost 2.5x the steps for 1e-12)
    nu = TWO_PI * force.freq_hz.ravel()
    zs = vs_ = 0.0
    for j in (0, -1):
        X = _line_responses(table, float(table.spins[j]), force)
        zs = max(zs, float(np.abs(X).sum(axis=0).max()))
        vs_ = max(vs_, float(np.abs(nu[:, None] * X).sum(axis=0).max()))
    atol = rtol * np.concatenate([np.full(nz, zs), np.full(nz, vs_)])
    nc, m = force.amplitude.shape
    w_f, p_f = TWO_PI * force.freq_hz.ravel(), force.phase.ravel()
    A_f = np.zeros((nc, nc * m))  # q = A_f cos(w_f t + p_f)
    for c in range(nc):
        A_f[c, c * m : (c + 1) * m] = force.amplitude[c]
    merged = nc * m <= 2 * nz  # few lines: B A_f joins the operator, one product a step
    if merged:
        L = np.concatenate([L[:, :, : 2 * nz], np.einsum("szc,cj->szj", L[:, :, 2 * nz :], A_f)], axis=2)
    spin_of = _scalar_spin(profile)
    s0 = float(table.spins[0])
    ds = float(table.spins[1] - table.spins[0]) if len(table.spins) > 1 else 1.0
    last = len(table.spins) - 2
    u = np.zeros(L.shape[2])

    def rhs(tt, y):
        u[: 2 * nz] = y
        c = np.cos(w_f * tt + p_f)
        u[2 * nz :] = c if merged else A_f @ c
        if last < 0:
            a = L[0] @ u
        else:
            x = (spin_of(tt) - s0) / ds
            i = min(max(int(math.floor(x)), 0), last)
            w = x - i
            a = (1.0 - w) * (L[i] @ u) + w * (L[i + 1] @ u)
        return np.concatenate([y[nz:], a])

    y0 = np.zeros(2 * nz) if start == "rest" else steady_state(table, float(profile.spin(0.0)), force)
    sol = solve_ivp(rhs, (0.0, float(t[-1])), y0, method="DOP853", t_eval=t, rtol=rtol, atol=atol)
    if not sol.success:
        raise AnalysisError(f"integration: solve_ivp stopped: {sol.message}")
    return sol.y[:nz].T, sol.nfev


def _line_responses(table: OperatorTable, omega: float, force: ForceSignal) -> np.ndarray:
    """(n_lines, nz) complex X of each line a cos(nu t + phi) of the dynamic force at the spin omega: z = Re[X
    e^{i nu t}], X = (K + i nu C - nu^2)^-1 B_c a e^{i phi}."""
    K, C, B = (table.at(k, omega) for k in ("K", "C", "B"))
    nz = len(K)
    nu = TWO_PI * force.freq_hz.ravel()
    cols = np.repeat(np.arange(force.n_contacts), force.freq_hz.shape[1])
    rhs = (B[:, cols] * (force.amplitude * np.exp(1j * force.phase)).ravel()).T
    D = K[None] + 1j * nu[:, None, None] * C[None] - (nu * nu)[:, None, None] * np.eye(nz)[None]
    return np.linalg.solve(D, rhs[..., None])[..., 0]


def steady_state(table: OperatorTable, omega: float, force: ForceSignal) -> np.ndarray:
    """[z; z'] at t = 0 of the steady vibration under the dynamic force at the spin omega (``_line_responses``)."""
    X = _line_responses(table, omega, force)
    nu = TWO_PI * force.freq_hz.ravel()
    return np.concatenate([X.sum(axis=0).real, (1j * nu[:, None] * X).sum(axis=0).real])


def _scalar_spin(profile: SpeedProfile):
    """Omega(t) of the piecewise-linear profile for a scalar t, in Python floats (the integrator's inner loop)."""
    ts = [float(x) for x in profile.times]
    om = [float(v) / profile.rolling_radius for v in profile.speeds]
    if len(ts) == 1:
        return lambda t: om[0]

    def spin(t):
        if t <= ts[0]:
            return om[0]
        if t >= ts[-1]:
            return om[-1]
        k = bisect.bisect_right(ts, t) - 1
        return om[k] + (om[k + 1] - om[k]) * (t - ts[k]) / (ts[k + 1] - ts[k])

    return spin


def _gauge_amplitudes(table, profile, force, t, z) -> np.ndarray:
    """(n, ng, 2) fixed-frame [e~, e-] = Eg z + Gg q + static Q_static at the current spin."""
    om = profile.spin(t)
    Eg, Gg, Sg = table.at("Eg", om), table.at("Gg", om), table.at("static", om)
    q = force.dynamic(t)
    return (
        np.einsum("ngjz,nz->ngj", Eg, z) + np.einsum("ngjc,nc->ngj", Gg, q) + np.einsum("ngjc,c->ngj", Sg, force.static)
    )


def _channels(amps: np.ndarray, theta: np.ndarray, layout) -> tuple[np.ndarray, np.ndarray]:
    """S1, S2 (n, ng) of the fixed-frame harmonic-1 amplitudes amps (n, ng, 2) at the wheel's angle theta (n,):
    turned to the rotating frame (Eqs. 27-28 with the angle theta for Omega t) and read by the layout's gauges."""
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    rot = np.zeros(amps.shape[:2] + (2, 2))  # (n, ng, H+1 = 2, 2): harmonic 0 empty
    rot[:, :, 1, 0] = c * amps[..., 0] + s * amps[..., 1]
    rot[:, :, 1, 1] = -s * amps[..., 0] + c * amps[..., 1]
    return bridge_channels(rot, layout)


# -- the file -------------------------------------------------------------------------------------------------
def write_h5(record: VaryingSpeedRecord, path) -> None:
    """The record as a measured file for ``flexwheel reconstruct``: datasets ``time`` (s), ``bridge/S1``,
    ``bridge/S2`` (n, n_bridges), ``loads/Q`` (n, n_c, N: the true force), ``speed_kmh`` (n,); attributes
    ``contact_points``, ``gauge_points``, ``layout``, ``sample_rate_hz``, ``theta0_rad`` and the settings, the
    profile and the force as JSON."""
    import h5py

    with h5py.File(path, "w") as f:
        f["time"] = record.t
        f["bridge/S1"] = record.S1
        f["bridge/S2"] = record.S2
        f["loads/Q"] = record.Q
        f["speed_kmh"] = record.speed / KMH
        f.attrs["contact_points"] = record.contact_points
        f.attrs["gauge_points"] = record.gauge_points
        f.attrs["layout"] = record.layout
        f.attrs["sample_rate_hz"] = record.sample_rate_hz
        f.attrs["theta0_rad"] = record.theta0
        f.attrs["settings"] = json.dumps(record.settings.to_dict())
        f.attrs["speed_profile"] = json.dumps(
            {
                "times_s": record.profile.times.tolist(),
                "speeds_kmh": (record.profile.speeds / KMH).tolist(),
                "rolling_radius_m": record.profile.rolling_radius,
            }
        )
        f.attrs["force"] = json.dumps(record.force.to_dict())
        f.attrs["source"] = "flexwheel.model.varying_speed"
