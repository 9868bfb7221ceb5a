"""The wheelset reduced per harmonic for long coupled runs: modes below a cut-off plus a quasi-static residual.

**Frame and coordinates.** The reduction is written in the fixed frame (Eq. 34, the contacts fixed in space), on
the paper's real amplitudes W_h = [W~_h; W-_h] (``AxisymmetricModel.real_blocks(h, Omega, "eulerian")``, undivided:
2M, 2 Omega G, 2A - 2 Omega^2 B at h = 0). The gyroscopic and Eulerian terms (Omega G, 2 h Omega M, -Omega^2 (B +
h^2 M), the h Omega G stiffness) are kept whole in the reduced operators.

**Basis of harmonic h.** The non-rotating modes X of (M, K^_h(0)) with f_0 <= f_cut,h = fmax + h Omega / 2 pi (the
spin moves a harmonic's frequencies by up to h Omega in the fixed frame), computed on the real x = D^-1 q of
``system`` (half the size of W), plus the static responses K^_h(0)^-1 f of every load that acts: the contact forces,
the gauge functionals (radial strain, both parts), and the constant loads given (the preloaded axle boxes on
h = 1, the centrifugal load on h = 0), M-orthonormalised against the modes (``sweep.m_orthonormal_extend``, as
``wheel_receptance`` does). A real x-space vector X gives the pair of W-space vectors of the complex coefficients
1 and i (q = D T X, W~ = Re q, W- = -Im q):

    Phi = [[X_rz, -X_t], [-X_t, -X_rz]]     (X_rz: the r, z rows of T X; X_t: its theta rows),

so the pairs span exactly the complex x-space span, and Phi' M_b Phi = I (M has no r-theta coupling). At h = 0
W is real and the basis is T X / sqrt(2) (unit mass for the undivided 2M).

**Quasi-static residual.** The static vectors stand for the modes above the cut-off; their own frequencies
(tens of kHz, set by the mesh near the contact) are not dynamics. They are condensed statically (their mass,
damping and gyroscopic terms dropped, their stiffness coupling kept): with the basis split into modes z and
statics y,

    z'' + C_zz z' + K~ z = F~ f,     K~ = K_zz - K_zy K_yy^-1 K_yz,   F~ = Phi_z' F - K_zy K_yy^-1 Phi_y' F,
    y = K_yy^-1 (Phi_y' F f - K_yz z),   W = Psi z + Gamma f,   Psi = Phi_z - Phi_y K_yy^-1 K_yz,

f the loads' amplitudes (contact forces Q, then the constant loads), F their W-space vectors. The upward
displacement at the contacts is R z + G Q (+ the constant loads' part), R = c' Psi, G = c' Gamma_Q the residual
flexibility (n_contacts^2: the wheels coupled through the axle), the mode-acceleration form of the truncated
modes' quasi-static part; at Omega = 0 it is the exact c'(K^-1 - X Lambda^-1 X')c. The static state of the
reduced model under the constant loads is the Galerkin solution in the span of the basis, which holds their
static responses.

**Damping.** C = Omega G_b (+ Coriolis) + the suspension dampers C_f (fixed-frame velocity) + Rayleigh alpha M +
beta K_h(0) on the velocity of ``damping_frame``: "eulerian" on W', "lagrangian" on the rotating body's material
velocity W' + h Omega J W (the full path's damping in the rotating frame), which adds the circulatory h Omega
(alpha M + beta K) J to the stiffness.

The eigen-solve (modes and static vectors, independent of Omega) is cached on disk (``cache_root``), keyed by a
hash of the model's matrices, the harmonic, its cut-off and the load vectors.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from threadpoolctl import threadpool_limits

from .errors import AnalysisError
from .instrumentation import radial_strain_rows
from .modal import map_harmonics
from .sweep import m_orthonormal_extend
from .wheel_receptance import _modes_below

TWO_PI = 2.0 * np.pi
CACHE_VERSION = 1
DEFAULT_FMAX_HZ = 6000.0
DAMPING_FRAMES = ("lagrangian", "eulerian")


# -- cache -------------------------------------------------------------------------------------------------
def cache_root(cache=None) -> Path | None:
    """The reduction cache folder: ``cache`` if a path, None (no cache) if False, else $FLEXWHEEL_CACHE or
    ~/.cache/flexwheel, with ``reduction/`` below it."""
    if cache is False:
        return None
    if cache is None or cache is True:
        base = os.environ.get("FLEXWHEEL_CACHE") or str(Path.home() / ".cache" / "flexwheel")
    else:
        base = str(cache)
    return Path(base) / "reduction"


def _hash_arrays(h, *arrays) -> None:
    for a in arrays:
        if sp.issparse(a):
            a = sp.csr_array(a)
            a.sum_duplicates()
            a.sort_indices()
            for part in (a.data, a.indices, a.indptr, np.array(a.shape)):
                h.update(np.ascontiguousarray(part).tobytes())
        else:
            a = np.ascontiguousarray(np.asarray(a))
            h.update(str(a.dtype).encode() + str(a.shape).encode())
            h.update(a.tobytes())


def basis_key(model, h: int, f_cut_hz: float, rhs: np.ndarray) -> str:
    """SHA-256 of what a harmonic's basis depends on: the model's matrices (M, A, C, S: the suspension is in A),
    its free dofs at h, the cut-off and the static right-hand sides."""
    k = hashlib.sha256(f"flexwheel-reduction-{CACHE_VERSION}-h{h}-{float(f_cut_hz)!r}".encode())
    _hash_arrays(k, model.M, model.A, model.C, model.S, model.free_dofs(h), rhs)
    return k.hexdigest()


def _save(path: Path, **arrays) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)


# -- x-space (the real x = D^-1 q of ``system``) and the real W-space --------------------------------------
def _theta_mask(n: int) -> np.ndarray:
    m = np.zeros(n, bool)
    m[1::3] = True
    return m


def x_force(model, h: int, F: np.ndarray) -> np.ndarray:
    """The x-space force (free dofs, complex for h >= 1) of a W-space load F ([F~; F-], 2n; F~ alone, n, at
    h = 0): f_x = T' D^H (F~ - i F-), the same virtual work (Re f_x^H x = F'W)."""
    T = model.reduction(h)
    n = model.n
    if h == 0:
        return T.T @ F
    d = np.where(_theta_mask(n), 1j, 1.0)
    return T.T @ (np.conj(d) * (F[:n] - 1j * F[n:]))


def w_basis(model, h: int, V: np.ndarray) -> np.ndarray:
    """The W-space columns of real x-space vectors V (nf, k): (2n, 2k) [[X_rz, -X_t], [-X_t, -X_rz]] for h >= 1
    (coefficients 1 and i of each), (n, k) T V / sqrt(2) at h = 0 (unit undivided mass)."""
    Y = model.reduction(h) @ V
    if h == 0:
        return Y / np.sqrt(2.0)
    t = _theta_mask(model.n)
    Yt = np.where(t[:, None], Y, 0.0)
    Yrz = Y - Yt
    return np.block([[Yrz, -Yt], [-Yt, -Yrz]])


def w_field(model, h: int, V: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """w_basis(V) @ coef without forming the basis: (2n, ...) or (n, ...) at h = 0."""
    T = model.reduction(h)
    k = V.shape[1]
    if h == 0:
        return T @ (V @ coef) / np.sqrt(2.0)
    a = T @ (V @ coef[:k])
    b = T @ (V @ coef[k:])
    t = _theta_mask(model.n)
    if a.ndim > 1:
        t = t[:, None]
    return np.concatenate([np.where(t, -b, a), np.where(t, -a, -b)])


def _split(x: np.ndarray) -> list:
    """Real and imaginary parts of an x-space vector, the non-zero ones."""
    out = [x.real]
    if np.iscomplexobj(x) and np.abs(x.imag).max() > 1e-14 * max(np.abs(x).max(), 1e-300):
        out.append(x.imag)
    return out


# -- loads and outputs in W-space ------------------------------------------------------------------------
def gauge_rows(model, h: int, points) -> np.ndarray:
    """(n_gauges, 2, dim W) the fixed-frame radial-strain amplitudes [e~_h, e-_h] at the gauges as rows on W_h:
    e~ = ea W~ + h eb W-, e- = ea W- - h eb W~ (``instrumentation.gauge_amplitudes``; they commute with the
    frames' rotation, so the rotating-frame amplitudes are the fixed-frame ones rotated by h Omega t)."""
    n = model.n
    rows = []
    for p in points:
        ea, eb = (r.toarray().ravel() for r in radial_strain_rows(model, p))
        if h == 0:
            rows.append([ea, np.zeros(n)])
        else:
            rows.append([np.concatenate([ea, h * eb]), np.concatenate([-h * eb, ea])])
    return np.array(rows).reshape(len(rows), 2, n if h == 0 else 2 * n)


def contact_loads(contact_vectors: np.ndarray, h: int) -> np.ndarray:
    """(dim W, n_contacts) the W-space loads of unit upward contact forces (fixed frame: on W~, all h)."""
    c = np.asarray(contact_vectors, float)
    return c if h == 0 else np.vstack([c, np.zeros_like(c)])


# -- the basis: cached eigen-solve --------------------------------------------------------------------------
@dataclass
class HarmonicBasis:
    """Modes of harmonic h below f_cut_hz and the static vectors, x-space, M-orthonormal (first n_modes: modes)."""

    h: int
    f_cut_hz: float
    omega0: np.ndarray  # (n_modes,) rad/s, non-rotating
    V: np.ndarray  # (nf, n_modes + n_static)
    n_modes: int
    from_cache: bool = False
    key: str = ""

    @property
    def n_static(self) -> int:
        return self.V.shape[1] - self.n_modes


def harmonic_basis(model, h: int, f_cut_hz: float, rhs_w: np.ndarray, cache=None) -> HarmonicBasis:
    """The basis of harmonic h: modes of (M, K^_h(0)) with f <= f_cut_hz (shift-invert Lanczos) and the static
    responses to the W-space right-hand sides rhs_w (dim W, k), from the cache when it holds them."""
    xs = [v for j in range(rhs_w.shape[1]) for v in _split(x_force(model, h, rhs_w[:, j]))]
    key = basis_key(model, h, f_cut_hz, rhs_w)
    root = cache_root(cache)
    path = None if root is None else root / f"{key}.npz"
    if path is not None and path.is_file():
        try:
            with np.load(path) as z:
                return HarmonicBasis(h, float(z["f_cut_hz"]), z["omega0"], z["V"], int(z["n_modes"]), True, key)
        except (OSError, ValueError, KeyError):  # a damaged entry is recomputed and replaced
            pass
    M, _, K0 = model.lagrangian(h, 0.0)
    lu = spla.splu(sp.csc_array(K0), permc_spec="MMD_AT_PLUS_A")
    lam, X = _modes_below(M, K0, f_cut_hz, lu)
    if np.any(lam <= 0):
        raise AnalysisError(f"reduction: harmonic {h} has a rigid or unstable mode; suspend the wheelset first")
    V = m_orthonormal_extend(M, X, [lu.solve(x) for x in xs])
    out = HarmonicBasis(h, float(f_cut_hz), np.sqrt(lam), V, X.shape[1], False, key)
    if path is not None:
        _save(path, f_cut_hz=out.f_cut_hz, omega0=out.omega0, V=V, n_modes=out.n_modes)
    return out


# -- one harmonic reduced and condensed -----------------------------------------------------------------------
@dataclass
class ReducedHarmonic:
    """Harmonic h, fixed frame, modes dynamic and the residual condensed (module docstring).

    z'' + C z' + K z = B Q + L l, with Q the contact forces and l the constant loads' amplitudes; upward
    displacement at the contacts R z + G Q + Gl l; gauge amplitudes (fixed frame) Eg z + Gg Q + Gl_g l; the field
    W = Psi z + Gamma [Q; l] (kept as x-space coefficients: ``field``)."""

    h: int
    basis: HarmonicBasis
    K: np.ndarray  # (nz, nz)
    C: np.ndarray  # (nz, nz)
    B: np.ndarray  # (nz, nc)
    L: np.ndarray  # (nz, nl)
    R: np.ndarray  # (nc, nz)
    G: np.ndarray  # (nc, nc)
    Gl: np.ndarray  # (nc, nl)
    Eg: np.ndarray  # (ng, 2, nz)
    Gg: np.ndarray  # (ng, 2, nc)
    Glg: np.ndarray  # (ng, 2, nl)
    psi: np.ndarray  # (nb, nz) basis coefficients of Psi
    gamma: np.ndarray  # (nb, nc + nl) basis coefficients of Gamma
    static_frequencies_hz: np.ndarray  # the condensed static vectors' own frequencies (diagnostics)

    @property
    def n_z(self) -> int:
        return self.K.shape[0]

    @property
    def n_modes(self) -> int:
        return self.basis.n_modes

    def receptance(self, nu: np.ndarray) -> np.ndarray:
        """(nf, nc, nc) upward contact displacement per upward contact force at frequencies nu (rad/s)."""
        nz = self.n_z
        E = self.K[None] + 1j * nu[:, None, None] * self.C[None] - (nu * nu)[:, None, None] * np.eye(nz)[None]
        X = np.linalg.solve(E, np.broadcast_to(self.B + 0j, (len(nu),) + self.B.shape))
        return np.einsum("cz,wzd->wcd", self.R, X) + self.G[None]

    def gauge_receptance(self, nu: np.ndarray) -> np.ndarray:
        """(nf, ng, 2, nc) fixed-frame gauge amplitudes [e~, e-] per contact force at frequencies nu (rad/s)."""
        nz = self.n_z
        E = self.K[None] + 1j * nu[:, None, None] * self.C[None] - (nu * nu)[:, None, None] * np.eye(nz)[None]
        X = np.linalg.solve(E, np.broadcast_to(self.B + 0j, (len(nu),) + self.B.shape))
        return np.einsum("gjz,wzd->wgjd", self.Eg, X) + self.Gg[None]

    def coefficients(self, z: np.ndarray, f: np.ndarray) -> np.ndarray:
        """Basis coefficients of W = Psi z + Gamma f (f = [Q; l]); z (nz, ...) and f (nc + nl, ...) alike."""
        return self.psi @ z + self.gamma @ f


def _condense(Kf, nz):
    """(Kzz - Kzy Kyy^-1 Kyz, Kyy^-1 Kyz, lu of Kyy) of the full reduced stiffness Kf (nb, nb)."""
    Kzz, Kzy, Kyz, Kyy = Kf[:nz, :nz], Kf[:nz, nz:], Kf[nz:, :nz], Kf[nz:, nz:]
    if Kyy.shape[0] == 0:
        return Kzz, np.zeros((0, nz)), None
    import scipy.linalg as sla

    lu = sla.lu_factor(Kyy)
    Y = sla.lu_solve(lu, Kyz)
    return Kzz - Kzy @ Y, Y, lu


def reduce_harmonic(
    model,
    basis: HarmonicBasis,
    omega: float,
    contact_vectors: np.ndarray,
    constant_loads: np.ndarray,
    gauge_points,
    suspension_damping=None,
    alpha: float = 0.0,
    beta: float = 0.0,
    damping_frame: str = "lagrangian",
) -> ReducedHarmonic:
    """The condensed reduced operators of harmonic ``basis.h`` at spin omega (module docstring).

    contact_vectors (3N, nc): c of each contact (unit upward force); constant_loads (dim W, nl): W-space constant
    loads of unit amplitude on this harmonic (may have 0 columns); suspension_damping: C_f (3N x 3N) or None."""
    import scipy.linalg as sla

    h = basis.h
    nm, k = basis.n_modes, basis.V.shape[1]
    Phi = w_basis(model, h, basis.V)
    # columns: modes first (both coefficients at h >= 1), then the statics
    if h == 0:
        order = np.arange(k)
        nz = nm
    else:
        order = np.concatenate([np.arange(nm), k + np.arange(nm), np.arange(nm, k), k + np.arange(nm, k)])
        nz = 2 * nm
    Phi = Phi[:, order]
    Mb, Cb, Kb = model.real_blocks(h, omega, "eulerian")
    KT = sp.csr_array(Kb)
    CT = sp.csr_array(Cb)
    if suspension_damping is not None:
        Cf = sp.csr_array(suspension_damping)
        CT = CT + (2.0 * Cf if h == 0 else sp.block_diag([Cf, Cf], format="csr"))
    if alpha or beta:
        D = alpha * Mb + beta * model.real_stiffness(h, 0.0)
        CT = CT + D
        if damping_frame == "lagrangian" and h:
            n = model.n
            eye = sp.eye_array(n, format="csr")
            J = sp.block_array([[None, eye], [-eye, None]], format="csr")
            KT = KT + h * omega * (D @ J)
    mass = Phi.T @ (Mb @ Phi)
    if np.abs(mass - np.eye(mass.shape[0])).max() > 1e-8:
        raise AnalysisError("reduction: the basis is not M-orthonormal in W-space (a mass with r-theta coupling?)")
    Kf = Phi.T @ (KT @ Phi)
    Cz = Phi[:, :nz].T @ (CT @ Phi[:, :nz])
    b = contact_loads(contact_vectors, h)
    F = np.column_stack([b, constant_loads]) if constant_loads.shape[1] else b
    Ff = Phi.T @ F
    Kt, Y, lu = _condense(Kf, nz)
    nb = Phi.shape[1]
    psi = np.zeros((nb, nz))
    psi[:nz] = np.eye(nz)
    gamma = np.zeros((nb, F.shape[1]))
    if lu is not None:
        psi[nz:] = -Y
        gamma[nz:] = sla.lu_solve(lu, Ff[nz:])
        Ft = Ff[:nz] - Kf[:nz, nz:] @ gamma[nz:]
        ws = np.sqrt(np.abs(sla.eigvals(Kf[nz:, nz:]).real))
    else:
        Ft = Ff[:nz]
        ws = np.zeros(0)
    rows = b.T @ Phi  # (nc, nb): the contact displacement rows (the same vectors as the forces)
    E = gauge_rows(model, h, gauge_points) if len(gauge_points) else np.zeros((0, 2, Phi.shape[0]))
    Erows = np.einsum("gjw,wb->gjb", E, Phi)
    nc = b.shape[1]
    inv = np.argsort(order)  # coefficient order back to the basis' own (``field``)
    return ReducedHarmonic(
        h=h,
        basis=basis,
        K=Kt,
        C=Cz,
        B=Ft[:, :nc],
        L=Ft[:, nc:],
        R=rows @ psi,
        G=(rows @ gamma)[:, :nc],
        Gl=(rows @ gamma)[:, nc:],
        Eg=Erows @ psi,
        Gg=(Erows @ gamma)[:, :, :nc],
        Glg=(Erows @ gamma)[:, :, nc:],
        psi=psi[inv],
        gamma=gamma[inv],
        static_frequencies_hz=np.sort(ws) / TWO_PI,
    )


# -- the wheelset -------------------------------------------------------------------------------------------
@dataclass
class ReducedWheelset:
    """Every harmonic of the suspended wheelset reduced (``reduce_wheelset``)."""

    model: object
    omega: float
    fmax_hz: float
    harmonics: list
    parts: list  # ReducedHarmonic per harmonic
    n_contacts: int
    load_names: list  # the constant loads: (harmonic, name) per column of each part's L
    gauge_points: np.ndarray
    damping: tuple = (0.0, 0.0)
    damping_frame: str = "lagrangian"
    cache_hits: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def n_modes(self) -> dict:
        return {p.h: p.n_modes for p in self.parts}

    @property
    def n_coordinates(self) -> int:
        return sum(p.n_z for p in self.parts)

    def receptance(self, freq_hz) -> np.ndarray:
        """(nf, nc, nc) fixed-frame contact receptance of the reduced model (m/N), summed over the harmonics."""
        nu = TWO_PI * np.asarray(freq_hz, float)
        return sum(p.receptance(nu) for p in self.parts)

    def static_coordinates(self, Q: np.ndarray, loads: dict) -> list:
        """The reduced model's static z per harmonic under contact forces Q (nc,) and the constant loads'
        amplitudes ``loads`` {h: (nl_h,)}."""
        out = []
        for p in self.parts:
            rhs = p.B @ Q + p.L @ loads.get(p.h, np.zeros(0))
            out.append(np.linalg.solve(p.K, rhs))
        return out

    def fields(self, z: list, Q: np.ndarray, loads: dict) -> np.ndarray:
        """The fixed-frame field W (H+1, 2, 3N) of the reduced state: z per harmonic, contact forces Q, loads."""
        n = self.model.n
        H = max(self.harmonics)
        W = np.zeros((H + 1, 2, n))
        for p, zh in zip(self.parts, z):
            f = np.concatenate([Q, loads.get(p.h, np.zeros(0))])
            w = w_field(self.model, p.h, p.basis.V, p.coefficients(zh, f))
            W[p.h, 0] = w[:n]
            if p.h:
                W[p.h, 1] = w[n:]
        return W


def reduce_wheelset(
    model,
    omega: float,
    harmonics,
    fmax_hz: float = DEFAULT_FMAX_HZ,
    *,
    contact_vectors: np.ndarray,
    gauge_points=(),
    constant_loads: dict | None = None,
    suspension_damping=None,
    alpha: float = 0.0,
    beta: float = 0.0,
    damping_frame: str = "lagrangian",
    cache=None,
    jobs: int | None = 1,
    bases: dict | None = None,
) -> ReducedWheelset:
    """Reduce every harmonic of ``model`` (suspended; lumped to match the full time domain) at spin omega.

    contact_vectors (3N, nc): the contacts' unit upward forces; gauge_points: (r, z) of the gauges whose strains
    are kept (their static corrections join the basis); constant_loads: {h: [(name, W-space vector), ...]} of
    loads of constant amplitude (the axle boxes' preload, the centrifugal load) whose static responses join the
    basis of h; suspension_damping: C_f; alpha, beta: Rayleigh damping on the velocity of ``damping_frame``;
    cache: ``cache_root``'s argument; jobs: worker processes for the eigen-solves (``modal.map_harmonics``);
    bases: {h: HarmonicBasis} to use instead of solving (another reduction's ``part.basis``, e.g. at another spin:
    the operators at several spins on one basis share their coordinates z)."""
    if not (np.isfinite(fmax_hz) and fmax_hz > 0):
        raise AnalysisError(f"fmax_hz: expected a finite cut-off > 0 Hz, got {fmax_hz!r}")
    if damping_frame not in DAMPING_FRAMES:
        raise AnalysisError(f"damping_frame: expected 'lagrangian' or 'eulerian', got {damping_frame!r}")
    if not np.isfinite(omega):
        raise AnalysisError(f"omega: expected a finite spin (rad/s), got {omega!r}")
    hs = sorted(int(h) for h in harmonics)
    if not hs or hs[0] < 0 or len(set(hs)) != len(hs):
        raise AnalysisError(f"harmonics: expected distinct harmonics >= 0, got {harmonics!r}")
    gauge_points = np.asarray(gauge_points, float).reshape(-1, 2)
    constant_loads = constant_loads or {}
    cvec = np.asarray(contact_vectors, float)
    rhs = {}
    loads = {}
    for h in hs:
        cols = [contact_loads(cvec, h)]
        if len(gauge_points):
            E = gauge_rows(model, h, gauge_points)
            cols.append(E.reshape(-1, E.shape[-1]).T)
        named = constant_loads.get(h, [])
        loads[h] = np.column_stack([v for _, v in named]) if named else np.zeros((cols[0].shape[0], 0))
        cols.append(loads[h])
        rhs[h] = np.column_stack(cols)
    cuts = {h: float(fmax_hz + h * abs(omega) / TWO_PI) for h in hs}
    with threadpool_limits(1):  # small dense products: a threaded BLAS only waits on a shared machine
        if bases is not None:
            missing = [h for h in hs if h not in bases]
            if missing:
                raise AnalysisError(f"bases: no basis given for harmonic(s) {missing}")
            bases = [bases[h] for h in hs]
        else:
            bases = map_harmonics(_basis_of, model, hs, cuts, rhs, cache, jobs=jobs)
        parts = [
            reduce_harmonic(
                model, b, omega, cvec, loads[b.h], gauge_points, suspension_damping, alpha, beta, damping_frame
            )
            for b in bases
        ]
    names = [(h, name) for h in hs for name, _ in constant_loads.get(h, [])]
    return ReducedWheelset(
        model=model,
        omega=float(omega),
        fmax_hz=float(fmax_hz),
        harmonics=hs,
        parts=parts,
        n_contacts=cvec.shape[1],
        load_names=names,
        gauge_points=gauge_points,
        damping=(float(alpha), float(beta)),
        damping_frame=damping_frame,
        cache_hits=sum(b.from_cache for b in bases),
    )


def _basis_of(model, h, cuts, rhs, cache):
    return harmonic_basis(model, h, cuts[h], rhs[h], cache)
