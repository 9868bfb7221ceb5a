"""``flexwheel reconstruct``: the contact forces from the bridge signals of a run or of a measurement.

Inputs (``read_signals``):

- a ``flexwheel simulate`` result (``results.h5``: ``time``, ``bridge/S1``, ``bridge/S2`` (n, n_bridges), ``bridge/Qm``,
  ``loads/Q`` the true contact force, and the scenario in its attributes): the model is the run's (geometry, mesh,
  damping; on a track the suspended, pre-stressed wheelset, else the clamped one), the angle of channel 1's
  reference at t = 0 is 0 (the run's convention), the true force and Qm are compared;
- measured channels: a CSV file with a header (``time`` optional, ``S1_<b>``, ``S2_<b>`` for each bridge b = 0, 1,
  ..., optional ``Q_<c>`` true forces) or an HDF5 file with ``bridge/S1``, ``bridge/S2`` (n, n_bridges) and a ``time``
  dataset or a ``sample_rate_hz`` attribute. Bridge b sits on the wheel of contact b; the angle of channel 1's
  reference at t = 0 is not known and is taken from the static line (the phase of the demodulated mean against the
  model's static transfer with equal static loads on both wheels). A ``speed_kmh`` channel (CSV column or HDF5
  dataset, one value a sample) gives the running speed against time: the wheel's angle is its integral (times the
  factor the bridges' once-per-revolution line gives, ``angle_scale_from_signal``: a speedometer's scale error),
  the Kalman method's model follows it (``reconstruction_kalman.varying_kalman``), and the deconvolution, which
  takes one speed, refuses a speed that changes by more than DECONVOLUTION_SPEED_SPAN over the record.

Every input is checked before the model is built: missing channels, bridge count, uniform sampling, a sample rate
too low for the band (fs / 2 >= f_max + Omega / 2 pi: the channels carry the force's spectrum shifted by the spin),
a layout or speed that does not match the run's (speed within SPEED_TOLERANCE).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexwheel.model.errors import AnalysisError
from flexwheel.model.geometry import resolve_geometry
from flexwheel.model.instrumentation import bridge_layout
from flexwheel.model.reconstruction import (
    BridgeTransfer,
    TransferSettings,
    angle_scale_from_signal,
    check_layout,
    chirp_from_signal,
    deconvolve,
    demodulate_at,
    spin_from_signal,
)
from flexwheel.model.reconstruction_result import ReconstructionResult
from flexwheel.model.speed_profile import SpeedProfile
from flexwheel.model.system import assemble_model
from flexwheel.model.units import KMH, omega_from_speed

SPEED_TOLERANCE = 0.05  # the largest relative difference between the given speed and a run's
DECONVOLUTION_SPEED_SPAN = 0.01  # the deconvolution's largest change of speed over a record, relative to its mean
VARYING_SPEED = 1e-3  # a speed channel that changes by more than this (relative) makes the Kalman model follow it
MEASURED_H = 10  # harmonics a measured signal is taken to carry (the 16-gauge bridge passes h = 11 next)


@dataclass
class Signals:
    """Bridge channels S1, S2 (n, n_bridges) at uniform times t (n,), with what the source tells about them."""

    t: np.ndarray
    S1: np.ndarray
    S2: np.ndarray
    source: str
    kind: str  # "simulate" or "measured"
    true_force: np.ndarray | None = None
    qm: np.ndarray | None = None  # (n, n_bridges)
    attrs: dict = field(default_factory=dict)
    scenario: dict | None = None
    theta0: float | None = 0.0  # channel 1's reference angle at t = 0; None: from the static line
    speed_kmh: np.ndarray | None = None  # (n,) the running speed at the samples, where a channel gives it

    @property
    def fs(self) -> float:
        return 1.0 / float(self.t[1] - self.t[0])


def _uniform(t: np.ndarray, where: str) -> int:
    """Samples of t that are uniform (a run's last sample may be closer: dropped); error if not uniform."""
    if t.ndim != 1 or len(t) < 16:
        raise AnalysisError(f"{where}: need at least 16 samples, got {len(t)}")
    d = np.diff(t)
    if not (np.all(np.isfinite(t)) and d[0] > 0):
        raise AnalysisError(f"{where}: the times must be finite and increasing")
    n = len(t)
    if abs(d[-1] - d[0]) > 1e-6 * d[0]:
        n -= 1  # a run that ends between two output intervals writes a last, shorter sample
    if np.ptp(d[: n - 1]) > 1e-6 * d[0]:
        raise AnalysisError(f"{where}: the samples are not uniform (intervals {d.min():.6g} .. {d.max():.6g} s)")
    return n


def _need(f, name: str, path):
    if name not in f:
        raise AnalysisError(f"{name}: missing in {path} (a bridge's two channels bridge/S1, bridge/S2 are needed)")
    return f[name][:]


def read_signals(path, sample_rate_hz: float | None = None) -> Signals:
    """The bridge channels of a ``flexwheel simulate`` result or of a measured CSV / HDF5 file."""
    p = Path(path)
    if not p.is_file():
        raise AnalysisError(f"signals: file {str(p)!r} does not exist")
    if p.suffix.lower() == ".csv":
        return _read_csv(p, sample_rate_hz)
    import h5py

    try:
        f = h5py.File(p, "r")
    except OSError:
        raise AnalysisError(f"signals: {str(p)!r} is neither an HDF5 file nor a .csv file") from None
    with f:
        S1, S2 = _need(f, "bridge/S1", p), _need(f, "bridge/S2", p)
        if S1.ndim != 2 or S1.shape != S2.shape:
            raise AnalysisError(f"bridge/S2: shape {S2.shape} does not match bridge/S1's {S1.shape} (n, n_bridges)")
        attrs = {k: f.attrs[k] for k in f.attrs}
        if "scenario" in attrs:
            t = _need(f, "time", p)
            n = _uniform(t, "time")
            Q = _need(f, "loads/Q", p)
            Qm = f["bridge/Qm"][:] if "bridge/Qm" in f else None
            sc = json.loads(attrs["scenario"])
            return Signals(
                t[:n],
                S1[:n],
                S2[:n],
                str(p),
                "simulate",
                Q[:n],
                None if Qm is None else Qm[:n],
                attrs,
                sc,
                0.0,
            )
        if "time" in f:
            t = f["time"][:]
        elif "sample_rate_hz" in attrs or sample_rate_hz:
            fs = float(sample_rate_hz or attrs["sample_rate_hz"])
            t = np.arange(len(S1)) / fs
        else:
            raise AnalysisError(
                f"sample_rate_hz: {p} has no time dataset nor sample_rate_hz attribute; give --sample-rate-hz"
            )
        n = _uniform(t, "time")
        Q = f["loads/Q"][:n] if "loads/Q" in f else None
        speed = _speed_channel(f["speed_kmh"][:], len(S1), p) if "speed_kmh" in f else None
        return Signals(t[:n], S1[:n], S2[:n], str(p), "measured", Q, None, attrs, None, None, _cut(speed, n))


def _read_csv(p: Path, sample_rate_hz: float | None) -> Signals:
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError as e:
        raise AnalysisError(f"signals: {p} is not a UTF-8 text CSV file (byte {e.start})") from None
    except csv.Error as e:
        raise AnalysisError(f"signals: {p} is not a readable CSV file ({e})") from None
    if len(rows) < 2:
        raise AnalysisError(f"signals: {p} holds no samples")
    head = [h.strip() for h in rows[0]]
    try:
        data = np.array([[float(v) for v in r] for r in rows[1:] if r], float)
    except ValueError:
        raise AnalysisError(f"signals: {p} has a value that is not a number") from None
    if data.shape[1] != len(head):
        raise AnalysisError(f"signals: {p} has rows of {data.shape[1]} values for {len(head)} columns")
    col = {h: data[:, i] for i, h in enumerate(head)}
    nb = 0
    while f"S1_{nb}" in col or f"S2_{nb}" in col:
        for ch in ("S1", "S2"):
            if f"{ch}_{nb}" not in col:
                raise AnalysisError(f"{ch}_{nb}: missing in {p}; each bridge needs both channels S1_b, S2_b")
        nb += 1
    if nb == 0:
        raise AnalysisError(f"S1_0: missing in {p}; columns S1_b, S2_b for each bridge b = 0, 1, ... are needed")
    if "time" in col:
        t = col["time"]
    elif sample_rate_hz:
        t = np.arange(len(data)) / float(sample_rate_hz)
    else:
        raise AnalysisError(f"sample_rate_hz: {p} has no time column; give --sample-rate-hz")
    n = _uniform(t, "time")
    S1 = np.column_stack([col[f"S1_{b}"] for b in range(nb)])[:n]
    S2 = np.column_stack([col[f"S2_{b}"] for b in range(nb)])[:n]
    Q = None
    if all(f"Q_{c}" in col for c in range(nb)):
        Q = np.column_stack([col[f"Q_{c}"] for c in range(nb)])[:n]
    speed = _speed_channel(col["speed_kmh"], len(data), p) if "speed_kmh" in col else None
    return Signals(t[:n], S1, S2, str(p), "measured", Q, None, {}, None, None, _cut(speed, n))


def _speed_channel(v, n: int, path) -> np.ndarray:
    v = np.asarray(v, float)
    if v.shape != (n,):
        raise AnalysisError(f"speed_kmh: {path} has {v.shape} speed values for {n} samples (one a sample)")
    if not np.all(np.isfinite(v)) or v.min() <= 0:
        raise AnalysisError(f"speed_kmh: {path} has a speed that is not a finite value > 0 km/h")
    return v


def _cut(v, n):
    return None if v is None else v[:n]


def add_noise(sig: Signals, rms: float, seed: int = 0) -> None:
    """White Gaussian noise of ``rms`` times each channel's rms added to S1 and S2 (seeded)."""
    if not (np.isfinite(rms) and rms >= 0):
        raise AnalysisError(f"noise-rms: expected a finite fraction >= 0, got {rms!r}")
    if rms == 0:
        return
    rng = np.random.default_rng(seed)
    for name in ("S1", "S2"):
        x = getattr(sig, name)
        level = np.sqrt(np.mean(x**2, axis=0))
        setattr(sig, name, x + rms * level[None, :] * rng.standard_normal(x.shape))


@dataclass
class ReconstructRequest:
    """What ``flexwheel reconstruct`` asks, in SI except the speed (km/h, as given)."""

    speed_kmh: float | None  # None: the signals' speed channel
    geometry: str | None = None
    mesh_size: float | None = None
    layout: int = 16
    fmax_hz: float = 2000.0
    fmin_hz: float = 20.0
    method: str = "deconvolution"
    noise_rms: float = 0.0
    seed: int = 0
    sample_rate_hz: float | None = None
    support: str | None = None  # None: the run's (or suspended for a measurement)
    mass: str | None = None  # None: the run's (lumped, as the explicit step) or consistent for a measurement
    loss_factor: float | None = None  # None: the run's (0) or 1e-3 for a measurement
    rayleigh: tuple[float, float] | None = None  # (alpha 1/s, beta s); None: the run's (none for a measurement)
    damping_scale: float = 1.0  # the Rayleigh damping times this (a model error study)
    damper_scale: float = 1.0  # the primary suspension's dampers times this (a model error study)
    follow_speed: bool = True  # False: the Kalman model held at the mean speed (the angle still followed; a study)
    lam: float | None = None


def _geometry(req: ReconstructRequest, sig: Signals):
    sc = sig.scenario or {}
    name = req.geometry if req.geometry is not None else sc.get("geometry")
    geo = resolve_geometry(None if name in (None, "default") else name)
    size = req.mesh_size if req.mesh_size is not None else sc.get("mesh_size")
    if size is not None:
        geo = geo.with_mesh(size=float(size))
    for key, have, label in (("contact_points", geo.contacts, "contact"), ("gauge_points", geo.gauges, "gauge")):
        if key in sig.attrs:
            want = np.asarray(sig.attrs[key], float)
            pts = np.asarray(have, float)
            if key == "gauge_points":
                pts = pts[list(np.asarray(sig.attrs.get("gauges", range(len(want)))).astype(int))]
            if pts.shape != want.shape or not np.allclose(pts, want, atol=1e-9):
                raise AnalysisError(
                    f"geometry: its {label} points {pts.tolist()} differ from the run's {want.tolist()} ({sig.source})"
                )
    return geo


def speed_of(req: ReconstructRequest, sig: Signals, geo) -> tuple[SpeedProfile, str]:
    """(profile, source): the running speed over the record (time from its first sample) and where it comes from:
    "channel", the signals' speed channel (within SPEED_TOLERANCE of --speed-kmh where both are given); "bridges",
    a constant acceleration that the bridges' once-per-revolution line shows (``chirp_from_signal``, where the
    spin changes by more than VARYING_SPEED over the record); else "given", the speed given."""
    R = geo.rolling_radius
    if sig.speed_kmh is not None:
        v = np.asarray(sig.speed_kmh, float)
        if req.speed_kmh is not None and abs(req.speed_kmh - v.mean()) > SPEED_TOLERANCE * v.mean():
            raise AnalysisError(
                f"speed-kmh: {req.speed_kmh:g} km/h but the speed channel of {sig.source} has a mean of "
                f"{v.mean():.6g} km/h (more than {100 * SPEED_TOLERANCE:g} % apart)"
            )
        return SpeedProfile(sig.t - sig.t[0], v * KMH, R), "channel"
    if req.speed_kmh is None:
        raise AnalysisError(f"speed-kmh: give the running speed ({sig.source} has no speed_kmh channel)")
    omega = req.speed_kmh * KMH / R
    t = sig.t - sig.t[0]
    w0, alpha, _ = chirp_from_signal(t, sig.S1, sig.S2, omega, span=SPEED_TOLERANCE)
    T = float(t[-1])
    if abs(alpha) * T > VARYING_SPEED * abs(w0):
        return SpeedProfile(np.array([0.0, T]), np.array([w0, w0 + alpha * T]) * R, R), "bridges"
    return SpeedProfile.constant(req.speed_kmh * KMH, R), "given"


def check_request(req: ReconstructRequest, sig: Signals, geo) -> tuple[float, list, object, SpeedProfile, str]:
    """(omega, gauge points, layout, speed profile, its source: ``speed_of``) after every check on the request
    against the signals and the geometry."""
    if req.method not in ("deconvolution", "kalman"):
        raise AnalysisError(f"method: expected deconvolution or kalman, got {req.method!r}")
    if req.speed_kmh is not None and not (np.isfinite(req.speed_kmh) and req.speed_kmh > 0):
        raise AnalysisError(f"speed-kmh: the reconstruction needs a running speed > 0 km/h, got {req.speed_kmh!r}")
    if not (np.isfinite(req.fmax_hz) and 0 < req.fmin_hz < req.fmax_hz):
        raise AnalysisError(f"fmax-hz: need 0 < fmin-hz < fmax-hz, got {req.fmin_hz:g} and {req.fmax_hz:g}")
    if geo.rolling_radius is None:
        raise AnalysisError("geometry: it has no rolling_radius to turn the speed into the spin")
    profile, source = speed_of(req, sig, geo)
    v = profile.speed(sig.t - sig.t[0])
    mean_kmh = float(np.mean(v)) / KMH
    omega = omega_from_speed(mean_kmh, geo.rolling_radius)
    if req.method == "deconvolution" and np.ptp(v) > DECONVOLUTION_SPEED_SPAN * np.mean(v):
        what = "speed_kmh: the speed" if source == "channel" else "speed: the bridges' line shows the speed"
        raise AnalysisError(
            f"{what} changing from {v.min() / KMH:.4g} to {v.max() / KMH:.4g} km/h over the record; the "
            f"deconvolution takes one speed (within {100 * DECONVOLUTION_SPEED_SPAN:g} %): use --method kalman"
        )
    if "omega_rad_s" in sig.attrs:
        run_kmh = float(sig.attrs["omega_rad_s"]) * geo.rolling_radius / KMH
        if abs(mean_kmh - run_kmh) > SPEED_TOLERANCE * run_kmh:
            raise AnalysisError(
                f"speed-kmh: {mean_kmh:g} km/h but the run in {sig.source} is at {run_kmh:.6g} km/h "
                f"(more than {100 * SPEED_TOLERANCE:g} % apart)"
            )
    layout = bridge_layout(req.layout)
    if "layout" in sig.attrs and int(sig.attrs["layout"]) != req.layout:
        raise AnalysisError(
            f"layout: {req.layout} gauges asked but the run's bridges have {int(sig.attrs['layout'])} ({sig.source})"
        )
    H = int(sig.scenario["harmonics"]) if sig.scenario else MEASURED_H
    check_layout(layout, H)
    nb = sig.S1.shape[1]
    nc = len(geo.contacts)
    if nb != nc:
        raise AnalysisError(
            f"bridge/S1: {nb} bridge(s) in {sig.source} for the geometry's {nc} contacts; one bridge a wheel is needed"
        )
    top = float(v.max()) / geo.rolling_radius
    need = 2.0 * (req.fmax_hz + top / (2 * np.pi))
    if sig.fs < need * (1 - 1e-9):
        raise AnalysisError(
            f"sample_rate_hz: {sig.fs:.6g} Hz is too low for fmax {req.fmax_hz:g} Hz at {v.max() / KMH:g} km/h: the "
            f"channels carry the force's spectrum shifted by the spin, {top / (2 * np.pi):.4g} Hz; "
            f"need >= {need:.6g} Hz"
        )
    if sig.attrs.get("gauges") is not None and sig.kind == "simulate":
        points = np.asarray(sig.attrs["gauge_points"], float)
        contacts = [int(c) for c in sig.attrs["gauge_contacts"]]
        if sorted(contacts) != list(range(nc)):
            raise AnalysisError(f"gauges: the run's bridges sit on contacts {contacts}; one a wheel is needed")
    else:
        if len(geo.gauges) < nc:
            raise AnalysisError(f"geometry: {len(geo.gauges)} gauge point(s) for {nc} bridges")
        points = np.asarray(geo.gauges[:nc], float)
    return omega, points, layout, profile, source


def settings_for(req: ReconstructRequest, sig: Signals) -> TransferSettings:
    sc = sig.scenario or {}
    on_track = bool(sig.attrs.get("on_track", True)) if sig.kind == "simulate" else True
    support = req.support or ("suspended" if on_track else "clamped")
    d = sc.get("damping")
    ray = None
    if req.rayleigh is not None:
        ray = tuple(map(float, req.rayleigh))
    elif d and d.get("type") == "rayleigh":
        ray = (float(d["alpha"]), float(d["beta"]))
    elif d and d.get("type") == "modal":
        raise AnalysisError("damping: the run's modal damping has no transfer here; runs use Rayleigh damping")
    if ray is not None:
        ray = (ray[0] * req.damping_scale, ray[1] * req.damping_scale)
    loss = req.loss_factor if req.loss_factor is not None else (0.0 if sig.kind == "simulate" else 1e-3)
    mass = req.mass or ("lumped" if sig.kind == "simulate" else "consistent")
    return TransferSettings(
        support=support,
        prestress=support == "suspended",
        mass=mass,
        loss_factor=loss,
        rayleigh=ray,
        damper_scale=req.damper_scale,
    )


def static_phase(sig: Signals, transfer, angle) -> float:
    """theta0 from the static line: d = e^{-i theta0} T(0) Q0 with equal static loads on both wheels, d the
    channels demodulated at the wheel's angle from 0 (n,)."""
    d0 = demodulate_at(angle, sig.S1, sig.S2).mean(axis=0)
    T0 = transfer(np.array([0.0]))[0].sum(axis=1)
    return float(np.angle(np.sum(T0 * np.conj(d0))))


def reconstruct(sig: Signals, req: ReconstructRequest) -> ReconstructionResult:
    """Check, build the transfer at the (mean) speed, deconvolve, for the Kalman method filter and smooth, compare
    with the true force where known."""
    geo = _geometry(req, sig)
    omega, points, layout, profile, source = check_request(req, sig, geo)
    settings = settings_for(req, sig)
    settings.check()
    add_noise(sig, req.noise_rms, req.seed)
    notices = []
    t = sig.t - sig.t[0]
    channel = source != "given"  # the speed from a channel or the bridges' line: the angle its integral
    if channel:  # the channel's scale error (a speedometer's) corrected for the angle and the model alike
        scale, _ = angle_scale_from_signal(sig.S1, sig.S2, profile.angle(t))
        profile = SpeedProfile(profile.times, profile.speeds * scale, profile.rolling_radius)
        omega = spin = omega * scale
        notices.append(f"the speed channel times {scale:.6f} from the bridges' once-per-revolution line")
    else:  # the given speed is the model's; the bridges' own spin demodulates
        spin, _ = spin_from_signal(t, sig.S1, sig.S2, omega)
        notices.append(f"spin from the bridges' once-per-revolution line: {spin:.6g} rad/s (model at {omega:.6g})")
    model = assemble_model(geo)
    transfer = BridgeTransfer.build(model, omega, points, layout, req.fmax_hz, settings)
    turned = profile.angle(t) if channel else spin * t
    if sig.theta0 is None:
        phase0 = static_phase(sig, transfer, turned)
        notices.append(f"channel 1's angle at the first sample from the static line: {np.degrees(phase0):.3f} deg")
    else:
        phase0 = sig.theta0 + spin * sig.t[0]
    angle = phase0 + turned
    dec = deconvolve(t, sig.S1, sig.S2, transfer, req.fmax_hz, lam=req.lam, angle=angle)
    force, lower, upper, valid = dec.force, dec.lower, dec.upper, dec.valid
    extra = {}
    if req.method == "kalman":
        from flexwheel.model import reconstruction_kalman as rk

        # the condensed statics are accurate well below the cut-off: twice the deconvolution's (0.2 % to 1.9 kHz)
        fcut = 2.0 * transfer.f_cut_hz
        v = profile.speed(t)
        if channel and req.follow_speed and np.ptp(v) > VARYING_SPEED * np.mean(v):
            km = rk.varying_kalman(model, settings, profile, t, points, fcut, transfer.beta1)
            notices.append(f"the Kalman model follows the speed over {len(km.spins)} spins on one basis")
        else:
            km = rk.discretise(rk.reduced_harmonic_1(model, settings, spin, points, fcut), transfer.beta1, t[1] - t[0])
        inc = np.diff(dec.force[dec.valid], axis=0)
        q_ref = float(np.mean(inc**2)) / float(t[1] - t[0])
        static = np.fft.rfft(dec.force, axis=0)[0].real / len(t)
        est = rk.kalman_estimate(
            t, sig.S1, sig.S2, km, transfer.beta1, spin, phase0, dec.sigma_sample, static, q_ref, angle=angle
        )
        force, lower, upper = est.force, est.lower, est.upper
        valid = np.ones(len(t), bool)
        valid[: min(len(t) // 10, 200)] = False  # the filter's start-up (as in the likelihood)
        extra = {"kalman_q_n2_per_s": est.q, "kalman_states": km.n_s, "kalman_q_rule": "innovation likelihood"}
        extra["kalman_spins"] = len(km.spins) if isinstance(km, rk.VaryingKalman) else 1
        extra["kalman_noise_per_sample"] = est.sigma
    qm = None
    if sig.qm is not None:
        contacts = [int(c) for c in sig.attrs.get("gauge_contacts", range(sig.qm.shape[1]))]
        qm = np.zeros_like(sig.qm)
        qm[:, contacts] = sig.qm
    info = {
        **settings.to_dict(),
        "f_cut_hz": transfer.f_cut_hz,
        "fmax_hz": req.fmax_hz,
        "omega_rad_s": omega,
        "spin_from_signal_rad_s": spin,
        "speed_from": source,
        "speed_kmh_min": float(profile.speed(t).min()) / KMH,
        "speed_kmh_max": float(profile.speed(t).max()) / KMH,
        "layout": req.layout,
        "lambda_rel": dec.lam,
        "lambda_rule": "given" if req.lam is not None else "GCV",
        "noise_per_sample": dec.sigma_sample,
        "noise_added_rms": req.noise_rms,
        "noise_seed": req.seed,
        "band_sigmas": 2.0,
        "edge_s": dec.edge_s,
        "lines": dec.n_lines,
        "theta0_rad": float(phase0),
        "mesh_size": req.mesh_size if req.mesh_size is not None else (sig.scenario or {}).get("mesh_size"),
        "damping_scale": req.damping_scale,
        "source": sig.source,
        "source_kind": sig.kind,
        **extra,
    }
    res = ReconstructionResult(
        sig.t,
        force,
        lower,
        upper,
        valid,
        float(np.mean(profile.speed(t))) / KMH,
        req.method,
        info,
        sig.true_force,
        qm,
        band_hz=(req.fmin_hz, req.fmax_hz),
        notices=notices,
        noise=None if req.method == "kalman" else (dec.line_freq_hz, dec.noise_density),
    )
    res.compare()
    return res


def write_outputs(res: ReconstructionResult, out_dir) -> Path:
    """DIR/reconstruction.h5 (time, force, force_lower, force_upper, valid; the settings as attributes) and
    DIR/summary.json."""
    import h5py

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with h5py.File(out / "reconstruction.h5", "w") as f:
        f["time"] = res.time
        f["force"] = res.force
        f["force_lower"] = res.lower
        f["force_upper"] = res.upper
        f["valid"] = res.valid
        for k, v in res.settings.items():
            f.attrs[k] = "none" if v is None else v
        f.attrs["method"] = res.method
        f.attrs["speed_kmh"] = res.speed_kmh
        f["time"].attrs["units"] = "s"
        for k in ("force", "force_lower", "force_upper"):
            f[k].attrs["units"] = "N"
    res.to_json(out / "summary.json")
    return out
