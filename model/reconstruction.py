"""The vertical contact forces from the bridge signals of an instrumented wheelset: frequency-domain deconvolution.

**Forward model.** A bridge reads harmonic 1 of its gauges' radial strain (the 16-gauge layout passes h = 1 and
then h = 11, 13, ...; ``instrumentation``). Its two channels give one complex signal z = S1 - i S2 = beta_1 e_1(t)
(S1 = Re[beta_1 e_1], S2 = Re[i beta_1 e_1]), e_1 = e~_1 - i e-_1 the rotating-frame strain harmonic and beta_1 the
bridge's factor. A vertical force Q_k(t) = int Q^_k(nu) e^{i nu t} fixed in space at contact k drives harmonic 1 at
the rotating-frame frequencies Omega + nu (Eqs. 50-51, both signs of nu), so the demodulated signal

    d_g(t) = e^{-i Omega t} z_g(t) = sum_k int T_gk(nu) Q^_k(nu) e^{i nu t} dnu,   T_gk(nu) = beta_1 E_gk(nu),

is a time-invariant filter of the two (real) contact forces: E_gk(nu) the harmonic-1 strain at gauge g per unit
forcing of contact k at Eulerian frequency nu, from the reduced fixed-frame solve of ``wheel_receptance``
(``ReducedContactHarmonic``: the wheelset's non-rotating modes below a cut-off plus the static and first Krylov
corrections of the contact forces and the gauge functionals), with the run's damping: the suspension's dampers
(fixed frame), Rayleigh alpha M + beta K_0 and a loss factor on the rotating body (frequency nu + Omega). Both
wheels and the axle's cross-talk are in T (n_bridges x n_contacts).

**The static line on the suspension.** The linear transfer at nu = 0 of the suspended wheelset lifts it on its
springs by Q / k_v (80 mm at 100 kN); the rotating body's damping (Rayleigh alpha M + beta K_0 and the loss factor,
acting on the rotating-frame velocity Omega x displacement) drags that rigid offset tangentially and turns the
static strain by 17 degrees on the test wheelset. On the track the axle boxes are preloaded and the wheelset rests
where the rail holds it (a millimetre), so for the static line the body's damping is left out; every other line is
the small-signal response about that static state, damping included.

**Inverse.** On the DFT lines nu_k of a record, the line k and its mirror -k give for the real forces
(Q^(-nu) = conj Q^(nu)) the stacked system

    [D(nu_k); conj D(-nu_k)] = [T(nu_k); conj T(-nu_k)] Q^(nu_k)      (2 n_bridges equations, n_contacts unknowns)

solved by Tikhonov regularisation, Q^ = argmin |A Q^ - y|^2 + lambda^2 |Q^|^2 with one lambda for all lines: the
lines where the transfer is small against lambda are damped (s / (s^2 + lambda^2) on each singular value s). The
rule: lambda minimises the generalised cross-validation function (Golub, Heath & Wahba, Technometrics 21, 1979)
of the whole record, G = |(I - A A^#) y|^2 / tr(I - A A^#)^2, evaluated in closed form from the blocks' SVDs.
The static line (nu = 0, the static calibration's, the best-determined) is left unregularised. Lines above
``fmax_hz`` are not reconstructed (the force is band-limited there).

**Noise and the band.** With two bridges for two contacts the system is over-determined: the part of y outside
the range of A holds only sensor noise (and model error), so its power gives the noise variance of a DFT line,
sigma_D^2 = |P_perp y|^2 / (K (2 n_b - n_c)). Propagated through the (linear) estimator, white noise gives each
force a time-stationary variance sigma_q^2 = sigma_D^2 / N^2 sum_k w_k |R_k|^2 (w = 1 at 0 and Nyquist, 2 else);
the band is force +- 2 sigma_q. It does not hold the regularisation's bias or model error.

**Edges.** The DFT treats the record as periodic: near its ends the estimate takes signal from across the
wrap-around (the free vibration left by forces before the record, the jump between the force at the end and at
the start). ``edge_s`` is the half-length of the estimator's impulse response that holds 99.9 % of its energy;
samples within it of either end are flagged not valid (``Deconvolution.valid``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
from scipy.optimize import minimize_scalar

from .errors import AnalysisError, LayoutError
from .instrumentation import BridgeLayout
from .wheel_receptance import ReducedContactHarmonic

TWO_PI = 2.0 * np.pi
SUPPORTS = ("clamped", "suspended")
MASSES = ("consistent", "lumped")
BAND_SIGMAS = 2.0  # the uncertainty band: force +- 2 sigma of the propagated noise
CHUNK = 128  # frequencies solved at once (memory: CHUNK m^2 complex)


@dataclass(frozen=True)
class TransferSettings:
    """How the model behind the deconvolution is built: support, pre-stress, mass, damping, reduction cut-off."""

    support: str = "suspended"  # "suspended" (primary suspension, as on a track) or "clamped" (the paper's axle boxes)
    prestress: bool = True  # the centrifugal pre-stress at the speed (as the runs on a track)
    mass: str = "consistent"  # "consistent" or "lumped" (HRZ, the explicit time domain's)
    loss_factor: float = 0.0  # the wheelset's loss factor on the rotating body
    rayleigh: tuple[float, float] | None = None  # (alpha 1/s, beta s): C = alpha M + beta K_0 on the rotating body
    f_cut_hz: float | None = None  # modal cut-off (default 2 f_max + 2 Omega / 2 pi)
    damper_scale: float = 1.0  # the primary suspension's dampers times this (suspended; a model error study)

    def check(self) -> None:
        if self.support not in SUPPORTS:
            raise AnalysisError(f"support: expected one of {', '.join(SUPPORTS)}, got {self.support!r}")
        if self.mass not in MASSES:
            raise AnalysisError(f"mass: expected one of {', '.join(MASSES)}, got {self.mass!r}")
        if not (np.isfinite(self.loss_factor) and self.loss_factor >= 0):
            raise AnalysisError(f"loss_factor: expected a finite loss factor >= 0, got {self.loss_factor!r}")
        if self.rayleigh is not None:
            a, b = self.rayleigh
            if not (np.isfinite(a) and np.isfinite(b) and a >= 0 and b >= 0):
                raise AnalysisError(f"rayleigh: alpha, beta must be finite and >= 0, got {self.rayleigh!r}")
        if not (np.isfinite(self.damper_scale) and self.damper_scale >= 0):
            raise AnalysisError(f"damper_scale: expected a finite factor >= 0, got {self.damper_scale!r}")

    def to_dict(self) -> dict:
        return {
            "support": self.support,
            "prestress": self.prestress,
            "mass": self.mass,
            "loss_factor": self.loss_factor,
            "rayleigh_alpha": None if self.rayleigh is None else self.rayleigh[0],
            "rayleigh_beta": None if self.rayleigh is None else self.rayleigh[1],
            "f_cut_hz": self.f_cut_hz,
            "damper_scale": self.damper_scale,
        }


@dataclass
class _Clamped:
    """The wheelset on its geometry's clamps: no suspension dampers (the interface of ``SuspendedWheelset``)."""

    model: object
    damping: sp.csr_array


def wheelset_for(model, settings: TransferSettings, omega: float):
    """The wheelset (``.model``, ``.damping``) the transfer is built on: suspended or clamped, pre-stressed at
    omega or not, consistent or lumped mass; the default primary suspension's dampers times ``damper_scale``."""
    from .prestress import stress_stiffened
    from .suspension import PrimarySuspension, suspend

    settings.check()
    if settings.support == "suspended":
        base = PrimarySuspension()
        k = settings.damper_scale
        ws = suspend(
            model, replace(base, vertical_damping=k * base.vertical_damping, lateral_damping=k * base.lateral_damping)
        )
    else:
        ws = _Clamped(model, sp.csr_array((model.n, model.n)))
    m = ws.model
    if settings.prestress and omega > 0:
        m = stress_stiffened(m, omega)
    if settings.mass == "lumped":
        m = m.lumped()
    return replace(ws, model=m)


def check_layout(layout: BridgeLayout, harmonics: int) -> None:
    """The deconvolution reads harmonic 1: refuse a layout that passes another harmonic up to ``harmonics``."""
    passed = [h for h in range(harmonics + 1) if h != 1 and abs(layout.harmonic_factor(h)) > 1e-9]
    if abs(layout.harmonic_factor(1)) <= 1e-9:
        raise LayoutError(f"layout: the {layout.n}-gauge bridge does not pass harmonic 1")
    if passed:
        raise LayoutError(
            f"layout: the {layout.n}-gauge bridge passes harmonic {passed[0]} (within the model's H = {harmonics}) "
            "besides h = 1; the deconvolution reads harmonic 1 only: use the 16-gauge layout"
        )


@dataclass
class BridgeTransfer:
    """T(nu) (n_bridges, n_contacts): the demodulated bridge signal per contact force at Eulerian frequency nu."""

    reduced: ReducedContactHarmonic
    omega: float
    beta1: complex
    settings: TransferSettings
    f_cut_hz: float

    @classmethod
    def build(
        cls, model, omega: float, gauge_points, layout: BridgeLayout, fmax_hz: float, settings: TransferSettings
    ) -> BridgeTransfer:
        ws = wheelset_for(model, settings, omega)
        n_c = len(model.geometry.contacts)
        fc = settings.f_cut_hz if settings.f_cut_hz is not None else 2.0 * fmax_hz + 2.0 * omega / TWO_PI
        if not fc > fmax_hz:
            raise AnalysisError(f"f_cut_hz: the modal cut-off {fc:g} Hz must lie above fmax {fmax_hz:g} Hz")
        pts = [tuple(map(float, p)) for p in gauge_points]
        red = ReducedContactHarmonic.build(ws, 1, omega, fc, list(range(n_c)), pts)
        return cls(red, float(omega), complex(layout.harmonic_factor(1)), settings, float(fc))

    def __call__(self, nu) -> np.ndarray:
        """(nw, n_bridges, n_contacts) complex T at the signed Eulerian frequencies nu (rad/s)."""
        nu = np.atleast_1d(np.asarray(nu, float))
        r, s = self.reduced, self.settings
        m = r.K.shape[0]
        eye = np.eye(m)
        out = np.empty((len(nu), r.gauges.shape[0], r.b.shape[1]), complex)
        for a in range(0, len(nu), CHUNK):
            w = nu[a : a + CHUNK, None, None]
            L = r.K[None] + w * r.W[None] - w * w * eye[None] + 1j * w * r.C[None]
            w_rot = w + self.omega  # the rotating body's frequency (h = 1)
            # on the suspension the static line is the preloaded wheelset's, at rest where the rail holds it: no
            # rigid displacement on the springs for the rotating body's damping to drag (module docstring)
            body = np.ones_like(w) if s.support != "suspended" else (w != 0).astype(float)
            if s.rayleigh is not None:
                L = L + 1j * (body * w_rot) * (s.rayleigh[0] * eye[None] + s.rayleigh[1] * r.K0[None])
            if s.loss_factor:
                L = L + 1j * s.loss_factor * (body * np.sign(w_rot)) * r.K0[None]
            x = np.linalg.solve(L, np.broadcast_to(r.b + 0j, (L.shape[0],) + r.b.shape))
            out[a : a + CHUNK] = np.einsum("gm,wmj->wgj", r.gauges, x)
        return self.beta1 * out


def demodulate_at(angle, S1, S2) -> np.ndarray:
    """d = e^{-i theta} (S1 - i S2), (n, n_bridges): the bridge signals with the wheel's angle theta (n,) taken out."""
    z = np.asarray(S1, float) - 1j * np.asarray(S2, float)
    return np.exp(-1j * np.asarray(angle, float))[:, None] * z


def demodulate(t, S1, S2, omega: float, theta0: float = 0.0) -> np.ndarray:
    """``demodulate_at`` the angle Omega t + theta0 of a constant spin."""
    return demodulate_at(omega * np.asarray(t, float) + theta0, S1, S2)


def _windowed(S1, S2) -> np.ndarray:
    """h(t) (S1 - i S2), h a Hann window (it keeps the other lines' sidelobes off the once-per-revolution line)."""
    z = np.asarray(S1, float) - 1j * np.asarray(S2, float)
    return np.hanning(len(z))[:, None] * z


def _line_power(zw: np.ndarray, angle) -> float:
    """sum_b |sum_t zw_b(t) e^{-i theta(t)}|^2: the power of the line that follows the angle theta (n,)."""
    return float(np.sum(np.abs(np.exp(-1j * np.asarray(angle)) @ zw) ** 2))


def angle_scale_from_signal(S1, S2, angle, span: float = 0.05) -> tuple[float, complex]:
    """(s, line): the factor s on the wheel's angle (n,) (a speed profile's; Omega t at constant speed)
    that the bridges' own once-per-revolution line gives, and that line's complex sum.

    The static load makes z = S1 - i S2 a strong line that follows the angle (e^{i(theta(t) + theta0)} T(0) Q0): s
    maximises |sum_b sum_t h(t) z_b e^{-i s theta(t)}|^2 (h a Hann window, which keeps the other lines' sidelobes
    off the peak) over s within 1 +- span, on a grid of 1/8 of the record's line spacing (2 pi / (8 theta_span)),
    then by a bounded scalar search between the best point's neighbours. A speedometer's scale error (wheel wear,
    calibration) is such a factor. theta0 follows from the line against the static transfer
    (``scenarios.reconstruct.static_phase``)."""
    angle = np.asarray(angle, float)
    z = np.asarray(S1, float) - 1j * np.asarray(S2, float)
    zw = _windowed(S1, S2)
    sweep = angle[-1] - angle[0] + (angle[-1] - angle[-2])
    if not sweep > 0:
        raise AnalysisError("speed: the wheel does not turn over the record")
    step = TWO_PI / sweep / 8.0
    n = int(np.ceil(span / step))
    grid = 1.0 + step * np.arange(-n, n + 1)

    def power(ss):
        return np.array([_line_power(zw, sk * angle) for sk in ss])

    p = power(grid)
    i = int(np.clip(np.argmax(p), 1, len(grid) - 2))
    opt = minimize_scalar(
        lambda x: -power([x])[0] / p[i], bounds=(grid[i - 1], grid[i + 1]), method="bounded", options={"xatol": 1e-9}
    )
    best = float(opt.x)
    line = np.exp(-1j * best * angle) @ z  # (n_bridges,)
    return best, complex(np.sum(line))


def spin_from_signal(t, S1, S2, omega_guess: float, span: float = 0.05) -> tuple[float, complex]:
    """(Omega, line): the constant spin that the bridges' own once-per-revolution line gives
    (``angle_scale_from_signal`` on the angle omega_guess t)."""
    t = np.asarray(t, float)
    s, line = angle_scale_from_signal(S1, S2, omega_guess * t, span)
    return float(omega_guess * s), line


def chirp_from_signal(t, S1, S2, omega_guess: float, span: float = 0.05, max_change: float = 0.25):
    """(Omega_0, alpha, power ratio): the spin at t[0] and its constant rate (rad/s^2) that the bridges' own
    once-per-revolution line gives, and the line's power at (Omega_0, alpha) over its power at the best constant spin.

    The angle Omega_0 (t - t0) + alpha (t - t0)^2 / 2 of a constant acceleration (braking) maximises the power of
    the line, sum_b |sum_t h(t) z_b e^{-i theta(t)}|^2 (``angle_scale_from_signal``): for each alpha of a grid
    whose step moves the angle at the record's end by pi / 4 (over a change of the spin of up to ``max_change``
    of it over the record) the best Omega_0 on a grid of 1/8 of the line spacing, then both by Nelder-Mead from
    the best point. A wrong alpha smears the line, so the peak in alpha is as sharp as the record is long."""
    from scipy.optimize import minimize

    t = np.asarray(t, float)
    tc = t - t[0]
    T = tc[-1] + (tc[1] - tc[0])
    zw = _windowed(S1, S2)
    omega_c, _ = spin_from_signal(t, S1, S2, omega_guess, span)

    def power(w0, a):
        return _line_power(zw, w0 * tc + 0.5 * a * tc * tc)

    p_const = power(omega_c, 0.0)
    a_step = np.pi / 2.0 / T**2
    n_a = int(np.ceil(max_change * omega_c / T / a_step))
    w_step = TWO_PI / T / 8.0
    best = (p_const, omega_c, 0.0)
    for a in a_step * np.arange(-n_a, n_a + 1):
        # the spin at the start moves by -a T / 2 for the same mean spin
        w_mid = omega_c - 0.5 * a * T
        for w0 in w_mid + w_step * np.arange(-4, 5):
            p = power(w0, a)
            if p > best[0]:
                best = (p, w0, a)
    _, w0, a = best
    opt = minimize(
        lambda x: -power(w0 + x[0] * w_step, a + x[1] * a_step) / best[0],
        np.zeros(2),
        method="Nelder-Mead",
        options={"xatol": 1e-6, "fatol": 1e-12, "initial_simplex": [[0, 0], [0.5, 0], [0, 0.5]]},
    )
    w0, a = w0 + opt.x[0] * w_step, a + opt.x[1] * a_step
    return float(w0), float(a), power(w0, a) / p_const


@dataclass
class Deconvolution:
    """The reconstructed forces (n, n_contacts) N, their noise std (n_contacts,) N, and how they were found."""

    force: np.ndarray
    std: np.ndarray
    lam: float  # Tikhonov lambda, relative to the largest singular value of the transfer
    sigma_line: float  # noise std of one DFT line of d (strain units)
    sigma_sample: float  # noise std of one sample of each bridge channel (strain units)
    n_lines: int
    fmax_hz: float
    edge_s: float  # the inverse filter's half-length: samples closer than this to an end are not valid
    dt: float
    gcv: dict = field(default_factory=dict)
    line_freq_hz: np.ndarray | None = None  # (K,) the reconstructed lines
    noise_density: np.ndarray | None = None  # (K, n_contacts): the force noise's S(f), E|X_k|^2 = N S(f_k)

    @property
    def valid(self) -> np.ndarray:
        """(n,) True for samples at least ``edge_s`` from both ends of the record (the wrap-around left out)."""
        t = np.arange(self.force.shape[0]) * self.dt
        return (t >= self.edge_s - 1e-12) & (t <= t[-1] - self.edge_s + 1e-12)

    @property
    def lower(self) -> np.ndarray:
        return self.force - BAND_SIGMAS * self.std[None, :]

    @property
    def upper(self) -> np.ndarray:
        return self.force + BAND_SIGMAS * self.std[None, :]


def line_systems(d: np.ndarray, dt: float, transfer, fmax_hz: float):
    """(k, A, y): the rfft lines k with f_k <= fmax, A (K, 2 n_b, n_c) = [T(nu_k); conj T(-nu_k)] and
    y (K, 2 n_b) = [D_k; conj D_-k], D = fft(d)."""
    N = d.shape[0]
    D = np.fft.fft(d, axis=0)
    f = np.arange(N // 2 + 1) / (N * dt)
    k = np.flatnonzero(f <= fmax_hz * (1 + 1e-12))
    nu = TWO_PI * f[k]
    Tp, Tm = transfer(nu), transfer(-nu)
    A = np.concatenate([Tp, np.conj(Tm)], axis=1)
    y = np.concatenate([D[k], np.conj(D[(-k) % N])], axis=1)
    return k, A, y


def gcv_curve(s, c2, r_perp: float, n_perp: int, lams) -> np.ndarray:
    """G(lambda) = |residual|^2 / (tr(I - influence))^2 over all blocks: s (K, n) the blocks' singular values,
    c2 = |U' y|^2 (K, n) the data in their range, r_perp the data's power outside it, n_perp its dimension."""
    s2 = s * s
    out = np.empty(len(lams))
    for i, lam in enumerate(lams):
        f = lam * lam / (s2 + lam * lam)
        out[i] = (np.sum(f * f * c2) + r_perp) / (np.sum(f) + n_perp) ** 2
    return out


EDGE_ENERGY = 0.999  # the share of the inverse filter's energy within +- edge_s


def inverse_filter_length(Vh, filt, U, k, N: int) -> int:
    """Samples L such that the estimator's impulse response (force per demodulated signal, all lines, both
    mirrors) holds EDGE_ENERGY of its energy within lags |l| <= L: a sample closer than L to an end of the record
    takes signal from across the wrap-around."""
    R = np.einsum("kij,ki,kai->kja", np.conj(Vh), filt, np.conj(U))  # (K, nc, 2nb)
    nb = R.shape[2] // 2
    full = np.zeros((N, R.shape[1], nb), complex)
    full[k] = R[:, :, :nb]  # the response to D at +nu_k
    full[(-k) % N] += np.conj(R[:, :, nb:])  # and to D at -nu_k (entered conjugated)
    g = np.fft.ifft(full, axis=0)
    e = np.sum(np.abs(g) ** 2, axis=(1, 2))
    lag = np.minimum(np.arange(N), N - np.arange(N))
    order = np.argsort(lag, kind="stable")
    cum = np.cumsum(e[order]) / e.sum()
    return int(lag[order][np.searchsorted(cum, EDGE_ENERGY)])


def perp_noise(resid, k, N: int, nb: int, nc: int, edge: int) -> float:
    """sigma_D^2, the noise variance of one DFT line, from the data outside the transfer's range (resid (K, 2nb)):
    taken back to the time domain and averaged over the samples at least ``edge`` from the ends (the wrap-around
    is model error, not noise). Of white noise the residual holds (2 nb - nc) / (2 nb) of the 2K lines of N."""
    full = np.zeros((N, nb), complex)
    full[k] = resid[:, :nb]
    full[(-k) % N] += np.conj(resid[:, nb:]) * (k != 0)[:, None]
    e = np.fft.ifft(full, axis=0)
    inner = e[edge : N - edge] if N - 2 * edge >= N // 4 else e[N // 4 : N - N // 4]
    per_sample = float(np.mean(np.abs(inner) ** 2))  # complex d, per bridge
    lines = 2 * len(k) - int(np.sum(k == 0))
    return per_sample * N / (lines / N) * (2 * nb) / (2 * nb - nc)


def deconvolve(
    t,
    S1,
    S2,
    transfer: BridgeTransfer,
    fmax_hz: float,
    theta0: float = 0.0,
    lam: float | None = None,
    spin: float | None = None,
    angle=None,
) -> Deconvolution:
    """The contact forces from the bridge channels S1, S2 (n, n_bridges) sampled at the uniform times t (s).

    theta0: channel 1's angle at t = 0; spin: the Omega to demodulate with (default the transfer's; the
    bridges' own, ``spin_from_signal``, where the speed is not known exactly); angle: the wheel's angle at the
    samples (n,) instead of theta0 + spin t (a speed that changes by a little; the transfer stays the one
    speed's); lam: Tikhonov lambda relative to the transfer's largest singular value, None: chosen by GCV."""
    t = np.asarray(t, float)
    S1, S2 = np.atleast_2d(S1), np.atleast_2d(S2)
    N, nb = S1.shape
    nc = transfer.reduced.b.shape[1]
    if 2 * nb <= nc:
        raise AnalysisError(f"bridges: {nb} bridge(s) for {nc} contacts; give a bridge on each wheel")
    dt = float(t[1] - t[0])
    if angle is not None:
        d = demodulate_at(angle, S1, S2)
    else:
        d = demodulate(t, S1, S2, transfer.omega if spin is None else spin, theta0)
    k, A, y = line_systems(d, dt, transfer, fmax_hz)
    U, s, Vh = np.linalg.svd(A, full_matrices=False)  # (K, 2nb, nc), (K, nc), (K, nc, nc)
    c = np.einsum("kai,ka->ki", np.conj(U), y)
    c2 = np.abs(c) ** 2
    r_perp = float(np.sum(np.abs(y) ** 2) - np.sum(c2))
    n_perp = len(k) * (2 * nb - nc)
    edge0 = inverse_filter_length(Vh, s / (s * s + 1e-300), U, k, N)  # unregularised, a first look at the edges
    sigma_D2 = perp_noise(y - np.einsum("kai,ki->ka", U, c), k, N, nb, nc, edge0)
    smax = float(s.max())
    lams = smax * np.geomspace(1e-9, 1.0, 361)
    G = gcv_curve(s, c2, r_perp, n_perp, lams)
    if lam is None:
        i = int(np.argmin(G))
        lam_abs = lams[i]
    else:
        if not (np.isfinite(lam) and lam >= 0):
            raise AnalysisError(f"lambda: expected a finite Tikhonov parameter >= 0, got {lam!r}")
        lam_abs = lam * smax
    lam_k = np.where(k == 0, 0.0, lam_abs)[:, None]  # the static line, the best determined, unregularised
    filt = s / (s * s + lam_k**2)  # (K, nc)
    X = np.einsum("kij,ki->kj", np.conj(Vh), filt * c)  # V diag(filt) U' y
    spec = np.zeros((N // 2 + 1, nc), complex)
    spec[k] = X
    force = np.fft.irfft(spec, n=N, axis=0)
    # noise propagation: |R_k|^2 per contact, lines weighted by their mirror
    g = np.einsum("kic,ki->kc", np.abs(Vh) ** 2, filt * filt)
    w = np.where((k == 0) | (2 * k == N), 1.0, 2.0)
    std = np.sqrt(sigma_D2 * np.sum(w[:, None] * g, axis=0)) / N
    edge = inverse_filter_length(Vh, filt, U, k, N) * dt
    return Deconvolution(
        force,
        std,
        float(lam_abs / smax),
        float(np.sqrt(sigma_D2)),
        float(np.sqrt(sigma_D2 / N / 2.0)),
        int(len(k)),
        float(fmax_hz),
        float(edge),
        dt,
        {"lambda_rel": (lams / smax).tolist(), "gcv": G.tolist()},
        k / (N * dt),
        sigma_D2 * g / N,
    )
