"""The contact forces from the bridge signals by a joint input-state estimator on the reduced model (method b).

**Model.** Harmonic 1 of the wheelset in the fixed frame on the reduced, condensed basis of ``reduction``
(``reduce_wheelset``: the non-rotating modes below f_max + Omega / 2 pi, the static responses of the contact forces
and the gauge functionals condensed as a quasi-static residual; the rotating body's Rayleigh damping on its
material velocity, the suspension's dampers on the fixed-frame velocity):

    z'' + C z' + K z = B Q,    [e~, e-]_g = Eg z + Gg Q     (fixed-frame gauge amplitudes, harmonic 1)

and a bridge's demodulated signal d = e^{-i theta(t)} (S1 - i S2) = beta_1 (e~ - i e-) (``reconstruction``). The
input is a state: each contact force a random walk, Q_{k+1} = Q_k + w_k, held over the step. The augmented state
s = [z, z', Q] is discretised exactly over a sample (zero-order hold), and the measurement y = [Re d; Im d] of each
bridge has white noise of the channels' variance.

**Estimator.** The record's mean (the static state, with the preloaded axle boxes on the suspension) is taken out
and the static force is the deconvolution's static line (``reconstruction.deconvolve``); the dynamic forces are
the Kalman filter's from an unknown start (the wheelset may be vibrating when the record begins: covariance of
the open-loop spread), its Riccati recursion run over the record, and the Rauch-Tung-Striebel smoother with the
same gains. (scipy's discrete algebraic Riccati solver gave likelihoods that
moved by 25 % between two runs of the same input on this lightly damped, partly unobservable model, and with them
the choice of q; the recursion does not.) The force held over a step stands for its mean over the step, the force
half a step later: the estimate is shifted back by half a sample. Rules: the measurement noise is the
deconvolution's estimate from the residual outside the transfer's range; the random walk's increment variance q
maximises the innovations' likelihood over a grid of factors of the deconvolution's own mean squared increment.
The band is +- 2 sigma of the smoother's steady-state covariance of Q.

**A changing speed** (``varying_kalman``): harmonic 1 reduced on the basis of the record's top spin, then at each
spin of a grid no more than SPIN_STEP apart on that basis (the coordinates z the same at every spin), each
discretised as above; the step k -> k+1 takes Phi at the spin of t_k + dt / 2 and the sample k the measurement rows
at the spin of t_k, linearly interpolated between the grid's spins; the demodulation is at the wheel's angle (the
integral of the speed). Without a steady state the Riccati recursion runs over every step; the smoother recomputes
each segment's gains from the predicted covariances kept at checkpoints (memory START_MAX_BYTES), and runs the
smoothed covariance backwards along, so the band follows the speed. The deconvolution that gives the static force,
q's reference and the noise works at the mean speed; its residual then holds the one-speed model's error as well as
the noise, so the noise variance is also chosen by the innovations' likelihood, over factors <= 1 of it (q, then
the noise, then q again). The angular acceleration's own terms are left out (``varying_speed`` gives their size).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from threadpoolctl import threadpool_limits

from .errors import AnalysisError
from .reconstruction import BAND_SIGMAS, TransferSettings, demodulate, demodulate_at, wheelset_for
from .reduction import reduce_wheelset
from .response import contact_force

TWO_PI = 2.0 * np.pi
Q_FACTORS = 10.0 ** np.arange(-2.0, 2.01, 0.5)  # the grid of the random walk's intensity, times the reference
R_FACTORS = 10.0 ** np.arange(-4.0, 0.01, 0.25)  # at a changing speed: the noise variance's, times the residual's


@dataclass
class KalmanModel:
    """The discrete augmented system s_{k+1} = Phi s_k + w_k, y_k = H s_k + v_k, and what built it."""

    Phi: np.ndarray
    Gw: np.ndarray  # process noise of a unit increment intensity on each contact (n_s, n_s, n_c)
    H: np.ndarray
    n_z: int
    n_c: int
    dt: float
    part: object = None  # the ReducedHarmonic

    @property
    def n_s(self) -> int:
        return self.Phi.shape[0]


def reduced_harmonic_1(model, settings: TransferSettings, omega: float, gauge_points, fmax_hz: float, basis=None):
    """``reduction.ReducedHarmonic`` of harmonic 1 of the wheelset the settings describe (its damping included);
    ``basis``: another one's ``part.basis`` to share its coordinates (a model at several speeds)."""
    if settings.loss_factor:
        raise AnalysisError("loss_factor: the time-domain estimator takes Rayleigh damping only; give loss factor 0")
    ws = wheelset_for(model, settings, omega)
    m = ws.model
    nc = len(m.geometry.contacts)
    cvec = np.column_stack([contact_force(m, c) for c in range(nc)])
    alpha, beta = settings.rayleigh or (0.0, 0.0)
    damping = ws.damping if ws.damping.nnz else None
    red = reduce_wheelset(
        m,
        omega,
        [1],
        fmax_hz,
        contact_vectors=cvec,
        gauge_points=np.asarray(gauge_points, float),
        suspension_damping=damping,
        alpha=alpha,
        beta=beta,
        damping_frame="lagrangian",
        bases=None if basis is None else {1: basis},
    )
    return red.parts[0]


def measurement_rows(part, beta1: complex) -> tuple[np.ndarray, np.ndarray]:
    """(Hz (2 n_b, n_z), HQ (2 n_b, n_c)): [Re d_b; Im d_b] = Hz z + HQ Q with d = beta_1 (e~ - i e-)."""
    br, bi = beta1.real, beta1.imag
    e1, e2 = part.Eg[:, 0, :], part.Eg[:, 1, :]
    g1, g2 = part.Gg[:, 0, :], part.Gg[:, 1, :]
    Hz = np.vstack([br * e1 + bi * e2, bi * e1 - br * e2])
    HQ = np.vstack([br * g1 + bi * g2, bi * g1 - br * g2])
    return Hz, HQ


def discretise(part, beta1: complex, dt: float) -> KalmanModel:
    """Exact zero-order-hold discretisation of [z, z', Q]; the process noise of a unit-intensity random walk."""
    nz, nc = part.K.shape[0], part.B.shape[1]
    n = 2 * nz + nc
    A = np.zeros((n, n))
    A[:nz, nz : 2 * nz] = np.eye(nz)
    A[nz : 2 * nz, :nz] = -part.K
    A[nz : 2 * nz, nz : 2 * nz] = -part.C
    A[nz : 2 * nz, 2 * nz :] = part.B
    Phi = sla.expm(A * dt)
    # the force held over each step changes at the samples: a discrete random walk of increment variance q dt
    # (a continuous one inside the step would let the structure see part of the next increment, which the held
    # force of Phi does not: that mismatch cost 7 % of a 250 Hz tone)
    Gw = np.zeros((n, n, nc))
    for c in range(nc):
        Gw[2 * nz + c, 2 * nz + c, c] = dt
    Hz, HQ = measurement_rows(part, beta1)
    H = np.hstack([Hz, np.zeros_like(Hz), HQ])
    return KalmanModel(Phi, Gw, H, nz, nc, dt, part)


@dataclass
class KalmanEstimate:
    force: np.ndarray  # (n, n_c) N, the dynamic part plus the static force
    std: np.ndarray  # (n_c,) at one speed (the steady state), (n, n_c) at a changing speed
    q: float  # the random walk's increment intensity (N^2 / s)
    loglik: dict = field(default_factory=dict)
    sigma: float = 0.0  # the measurement noise's std per channel sample the filter took

    @property
    def lower(self):
        return self.force - BAND_SIGMAS * np.atleast_2d(self.std)

    @property
    def upper(self):
        return self.force + BAND_SIGMAS * np.atleast_2d(self.std)


def _scaled(km: KalmanModel, q: float, r2: float):
    """(Phi_s, H_s, Q_s, scale): the system on scaled variables (each state per its open-loop scale, the
    measurements per the noise std), so that the Riccati solve and the smoother are well conditioned."""
    Qd = q * km.Gw.sum(axis=2)
    nq = km.n_c
    lyap = sla.solve_discrete_lyapunov(km.Phi[:-nq, :-nq], Qd[:-nq, :-nq] + _forced(km, q))
    scale = np.sqrt(np.clip(np.diag(lyap), 0, None))
    scale = np.concatenate([np.where(scale > 0, scale, 1.0), np.full(nq, np.sqrt(q * km.dt))])
    Ti = np.diag(1.0 / scale)
    Qs = Ti @ Qd @ Ti
    Qs = 0.5 * (Qs + Qs.T) + 1e-12 * np.eye(km.n_s)
    Phs, Hs = _with_scale(km, scale, r2)
    return Phs, Hs, Qs, scale


def _with_scale(km: KalmanModel, scale: np.ndarray, r2: float):
    """(Phi_s, H_s) of ``km`` on the scaled variables of ``scale``."""
    return km.Phi * (scale[None, :] / scale[:, None]), km.H * scale[None, :] / np.sqrt(r2)


def _forced(km: KalmanModel, q: float) -> np.ndarray:
    """A state-noise stand-in for the structure driven by a force of the random walk's one-step spread."""
    nz2 = 2 * km.n_z
    Bq = km.Phi[:nz2, nz2:]  # the structure's response over a step to a held unit force
    return q * km.dt * 1e2 * (Bq @ Bq.T)


def half_sample_back(held: np.ndarray) -> np.ndarray:
    """The force at the samples from the values held over the steps that start there: a held value is the step's
    mean, the force half a step later, so the record is delayed by dt / 2 (a Fourier shift, exact in band)."""
    n = held.shape[0]
    X = np.fft.rfft(held, axis=0)
    X *= np.exp(-1j * np.pi * np.arange(X.shape[0]) / n)[:, None]
    if n % 2 == 0:
        X[-1] = X[-1].real  # the Nyquist line of a real record
    return np.fft.irfft(X, n=n, axis=0)


def _smoothed_covariance(P, Pf, J) -> np.ndarray:
    """The steady-state smoothed covariance of the scaled system: P_s = Pf + J (P_s - P) J'."""
    rhs = Pf - J @ P @ J.T
    return sla.solve_discrete_lyapunov(J, 0.5 * (rhs + rhs.T))


START_PRIOR = 1.0  # the initial state's covariance on the scaled variables: its open-loop spread
START_MAX_BYTES = 256 * 2**20  # the time-varying smoother gains kept at most; the last gain holds after


@dataclass
class FilterRun:
    """The filter over a record: predicted and filtered states, the start-up's smoother gains, the steady ones."""

    sp: np.ndarray
    sf: np.ndarray
    gains: list
    P: np.ndarray  # the last predicted covariance (the steady one once converged)
    Pf: np.ndarray  # the last filtered covariance
    J: np.ndarray  # the last smoother gain
    loglik: float


def _update(Pp, Phi, H, Qs, gain: bool = True):
    """One Riccati step on the scaled system (unit measurement noise): (K, S^-1, log det S, Pf, P_next, J), J the
    smoother's gain Pf Phi' P_next^-1 (None unless ``gain``)."""
    HP = H @ Pp
    S = HP @ H.T + np.eye(H.shape[0])
    Si = np.linalg.inv(S)
    K = HP.T @ Si
    Pf = Pp - K @ HP
    Pf = 0.5 * (Pf + Pf.T)
    W = Phi @ Pf
    Pn = W @ Phi.T + Qs
    J = np.linalg.solve(Pn, W).T if gain else None  # Pn is symmetric; round-off leaves it short of definite
    return K, Si, np.linalg.slogdet(S)[1], Pf, Pn, J


def run_filter(Phs, Hs, Qs, y, skip: int) -> FilterRun:
    """The Kalman filter on the scaled system from an unknown start (covariance START_PRIOR I): the Riccati recursion
    over the whole record (or the first START_MAX_BYTES of smoother gains, the last gain after: a stop on a
    convergence test was not reproducible, the lightly damped modes' covariance creeping below any tolerance); the
    innovations' Gaussian log-likelihood after ``skip`` samples."""
    n, ns = len(y), Phs.shape[0]
    cap = max(1, int(START_MAX_BYTES // (8 * ns * ns)))
    sp_ = np.zeros((n, ns))
    sf = np.zeros((n, ns))
    s = np.zeros(ns)
    Pp = START_PRIOR * np.eye(ns)
    gains, steady, ll = [], False, 0.0
    Si = logdet = K = Pf = J = None
    for k in range(n):
        sp_[k] = s
        if not steady:
            K, Si, logdet, Pf, Pp, J = _update(Pp, Phs, Hs, Qs)
            gains.append(J)
            steady = len(gains) >= cap
        e = y[k] - Hs @ s
        if k >= skip:
            ll -= 0.5 * (e @ Si @ e + logdet)
        sf[k] = s + K @ e
        s = Phs @ sf[k]
    return FilterRun(sp_, sf, gains, Pp, Pf, J, float(ll))


def smooth(run: FilterRun) -> np.ndarray:
    """Rauch-Tung-Striebel: the start-up's gains, then the steady one."""
    ss = run.sf.copy()
    for k in range(len(ss) - 2, -1, -1):
        Jk = run.gains[k] if k < len(run.gains) else run.J
        ss[k] = run.sf[k] + Jk @ (ss[k + 1] - run.sp[k + 1])
    return ss


# -- a changing speed -----------------------------------------------------------------------------------------
SPIN_STEP = 0.02  # the largest spacing of the model's spins, relative to the top spin


@dataclass
class VaryingKalman:
    """The discrete system at a grid of spins on one basis (the coordinates z alike at every spin), and where each
    step's midpoint and each sample fall on the grid: the step k -> k+1 takes Phi at the spin of t_k + dt / 2, the
    sample k the measurement rows at the spin of t_k, each interpolated linearly between the grid's spins."""

    models: list  # KalmanModel at each spin
    spins: np.ndarray  # (n_nodes,) rad/s, increasing
    step_at: tuple  # (node (n,), weight (n,))
    sample_at: tuple

    @property
    def n_z(self) -> int:
        return self.models[0].n_z

    @property
    def n_c(self) -> int:
        return self.models[0].n_c

    @property
    def n_s(self) -> int:
        return self.models[0].n_s

    @property
    def dt(self) -> float:
        return self.models[0].dt

    @property
    def reference(self) -> KalmanModel:
        """The model at the grid's middle spin (the scaling of the states)."""
        return self.models[len(self.models) // 2]


def spin_grid(lo: float, hi: float, step: float = SPIN_STEP) -> np.ndarray:
    """Spins from lo to hi (rad/s) no further apart than ``step`` times hi (one spin where lo == hi)."""
    if hi <= lo:
        return np.array([float(hi)])
    n = max(1, int(np.ceil((hi - lo) / (step * hi))))
    return np.linspace(lo, hi, n + 1)


def grid_weights(spins: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(node, weight): omega = (1 - w) spins[node] + w spins[node + 1] (node 0, weight 0 on a one-spin grid)."""
    omega = np.asarray(omega, float)
    if len(spins) == 1:
        return np.zeros(len(omega), int), np.zeros(len(omega))
    j = np.clip(np.searchsorted(spins, omega, side="right") - 1, 0, len(spins) - 2)
    w = np.clip((omega - spins[j]) / (spins[j + 1] - spins[j]), 0.0, 1.0)
    return j, w


def varying_kalman(model, settings, profile, t, gauge_points, fmax_hz: float, beta1: complex) -> VaryingKalman:
    """The discrete models over the spins of ``profile`` (``speed_profile.SpeedProfile``) at the samples t (uniform):
    harmonic 1 reduced on the basis of the top spin (its cut-off fmax_hz + Omega_max / 2 pi), then at each grid
    spin (``spin_grid``) on that basis, each discretised over a sample."""
    t = np.asarray(t, float)
    dt = float(t[1] - t[0])
    at_samples = profile.spin(t)
    at_steps = profile.spin(t + 0.5 * dt)
    spins = spin_grid(float(min(at_samples.min(), at_steps.min())), float(max(at_samples.max(), at_steps.max())))
    if spins[0] <= 0:
        raise AnalysisError("speed: the wheel must turn throughout the record (a speed > 0 km/h)")
    top = reduced_harmonic_1(model, settings, float(spins[-1]), gauge_points, fmax_hz)
    parts = [reduced_harmonic_1(model, settings, float(w), gauge_points, fmax_hz, top.basis) for w in spins[:-1]]
    models = [discretise(p, beta1, dt) for p in parts + [top]]
    return VaryingKalman(models, spins, grid_weights(spins, at_steps), grid_weights(spins, at_samples))


@dataclass
class ScaledVarying:
    """The scaled system at every grid spin (``_with_scale`` with one scale), interpolated per step and sample."""

    Phis: np.ndarray  # (n_nodes, ns, ns)
    Hs: np.ndarray  # (n_nodes, m, ns)
    Qs: np.ndarray
    step_at: tuple
    sample_at: tuple

    @staticmethod
    def _blend(stack, at, k):
        j, w = int(at[0][k]), float(at[1][k])
        return stack[j] if w == 0.0 else (1.0 - w) * stack[j] + w * stack[j + 1]

    def phi(self, k: int) -> np.ndarray:
        return self._blend(self.Phis, self.step_at, k)

    def h(self, k: int) -> np.ndarray:
        return self._blend(self.Hs, self.sample_at, k)


def scaled_varying(vk: VaryingKalman, q: float, r2: float) -> tuple[ScaledVarying, np.ndarray]:
    """(system, scale): every grid model on the reference model's scaled variables (``_scaled``)."""
    _, _, Qs, scale = _scaled(vk.reference, q, r2)
    pairs = [_with_scale(km, scale, r2) for km in vk.models]
    Phis = np.stack([p[0] for p in pairs])
    Hs = np.stack([p[1] for p in pairs])
    return ScaledVarying(Phis, Hs, Qs, vk.step_at, vk.sample_at), scale


@dataclass
class VaryingRun:
    """The filter over a record at a changing speed: predicted and filtered states, the predicted covariance at
    the checkpoints (every ``every`` steps, from which the smoother recomputes the gains)."""

    sp: np.ndarray
    sf: np.ndarray
    checkpoints: list
    every: int
    loglik: float


def run_filter_varying(sys: ScaledVarying, y, skip: int, every: int | None = None) -> VaryingRun:
    """The Kalman filter with the model of each step (``run_filter``'s recursion, no steady state); the predicted
    covariance kept every ``every`` steps (default: START_MAX_BYTES of the smoother's recomputed segment)."""
    n, ns = len(y), sys.Phis.shape[1]
    every = every or max(1, int(START_MAX_BYTES // (3 * 8 * ns * ns)))
    sp_ = np.zeros((n, ns))
    sf = np.zeros((n, ns))
    s = np.zeros(ns)
    Pp = START_PRIOR * np.eye(ns)
    checkpoints, ll = [], 0.0
    for k in range(n):
        if k % every == 0:
            checkpoints.append(Pp)
        sp_[k] = s
        H = sys.h(k)
        Phi = sys.phi(k)
        K, Si, logdet, _, Pp, _ = _update(Pp, Phi, H, sys.Qs, gain=False)
        e = y[k] - H @ s
        if k >= skip:
            ll -= 0.5 * (e @ Si @ e + logdet)
        sf[k] = s + K @ e
        s = Phi @ sf[k]
    return VaryingRun(sp_, sf, checkpoints, every, float(ll))


def smooth_varying(run: VaryingRun, sys: ScaledVarying, rows: slice) -> tuple[np.ndarray, np.ndarray]:
    """(smoothed states (n, ns), std of the states ``rows`` (n, len)): Rauch-Tung-Striebel with each step's gain,
    recomputed segment by segment from the checkpoints, and the smoothed covariance P_s,k = P_f,k + J_k (P_s,k+1 -
    P_k+1) J_k' along."""
    n = len(run.sf)
    ss = run.sf.copy()
    std = np.zeros((n, rows.stop - rows.start))
    Ps = None
    for c in range(len(run.checkpoints) - 1, -1, -1):
        k0, k1 = c * run.every, min((c + 1) * run.every, n)
        Pp = run.checkpoints[c]
        seg = []
        for k in range(k0, k1):
            _, _, _, Pf, Pn, J = _update(Pp, sys.phi(k), sys.h(k), sys.Qs)
            seg.append((Pf, Pn, J))
            Pp = Pn
        for k in range(k1 - 1, k0 - 1, -1):
            Pf, Pn, J = seg[k - k0]
            if k == n - 1:
                Ps = Pf
            else:
                ss[k] = run.sf[k] + J @ (ss[k + 1] - run.sp[k + 1])
                Ps = Pf + J @ (Ps - Pn) @ J.T
            std[k] = np.sqrt(np.clip(np.diag(Ps)[rows], 0.0, None))
    return ss, std


def kalman_estimate(
    t,
    S1,
    S2,
    km,
    beta1: complex,
    spin: float,
    theta0: float,
    sigma_channel: float,
    static_force,
    q_ref,
    angle=None,
) -> KalmanEstimate:
    """The forces from the channels by the filter and smoother (module docstring); ``km`` a ``KalmanModel`` (one
    speed: demodulated at spin t + theta0) or a ``VaryingKalman`` (a changing speed: demodulated at ``angle`` (n,),
    the wheel's angle at the samples). One BLAS thread (small dense products: a threaded BLAS only waits on a
    shared machine)."""
    if isinstance(km, VaryingKalman):
        if angle is None:
            raise AnalysisError("angle: a model at a changing speed needs the wheel's angle at the samples")
        d = demodulate_at(angle, S1, S2)
    else:
        d = demodulate(t, S1, S2, spin, theta0)
    with threadpool_limits(1):
        return _estimate(d, km, sigma_channel, static_force, q_ref)


def _estimate(d, km, sigma_channel, static_force, q_ref) -> KalmanEstimate:
    d = d - d.mean(axis=0)
    skip = min(len(d) // 10, 200)
    varying = isinstance(km, VaryingKalman)
    m = 2 * d.shape[1]

    def fit(fq: float, fr: float):
        """The filter at q = fq q_ref and the noise variance fr sigma^2; the likelihood of the unscaled
        measurements (the scaling's Jacobian, -(n - skip) m / 2 log(fr sigma^2), added back)."""
        r2 = fr * sigma_channel**2
        y = np.concatenate([d.real, d.imag], axis=1) / np.sqrt(r2)
        if varying:
            sys, scale = scaled_varying(km, fq * q_ref, r2)
            run = run_filter_varying(sys, y, skip)
        else:
            Phs, Hs, Qs, scale = _scaled(km, fq * q_ref, r2)
            sys, run = None, run_filter(Phs, Hs, Qs, y, skip)
        return run.loglik - 0.5 * (len(d) - skip) * m * np.log(r2), (run, scale, sys, r2)

    lls: dict = {}
    best = None

    def search(factors, which, other):
        nonlocal best
        for f in factors:
            key = (float(f), other) if which == "q" else (other, float(f))
            if key not in lls:
                ll, out = fit(*key)
                lls[key] = ll
                if best is None or ll > lls[best[0]]:
                    best = (key, out)
        return best[0]

    fq, fr = search(Q_FACTORS, "q", 1.0)
    if varying:  # the deconvolution's one-speed residual holds model error too: the noise by the likelihood as well
        fq, fr = search(R_FACTORS, "r", fq)
        fq, fr = search(Q_FACTORS, "q", fr)
    run, scale, sys, r2 = best[1]
    qi = slice(2 * km.n_z, 2 * km.n_z + km.n_c)
    if varying:
        ss, std = smooth_varying(run, sys, qi)
        std = std * scale[qi][None, :]
    else:
        ss = smooth(run)
        Ps = _smoothed_covariance(run.P, run.Pf, run.J)
        std = np.sqrt(np.clip(np.diag(Ps)[qi], 0.0, None)) * scale[qi]
    held = ss[:, qi] * scale[qi]
    dyn = half_sample_back(held)
    loglik = {f"q x{k[0]:g}, r x{k[1]:g}": v for k, v in lls.items()}
    return KalmanEstimate(dyn + np.asarray(static_force)[None, :], std, fq * q_ref, loglik, float(np.sqrt(r2)))
