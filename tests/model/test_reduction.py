"""The wheelset reduced per harmonic (model/reduction.py) against full sparse solves of the same model: the basis'
map between the x- and W-spaces, the static (residual) correction at rest, the fixed-frame contact receptance and
gauge strains at speed (undamped: ``harmonic_response``, the full solve ``wheel_receptance`` is checked against;
damped in either frame: direct solves of the paper's real blocks), the cut-off's convergence, the disk cache."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from flexwheel.model import reduction as red
from flexwheel.model.errors import AnalysisError
from flexwheel.model.prestress import stress_stiffened, with_prestress
from flexwheel.model.response import Tone, contact_force, harmonic_response
from flexwheel.model.suspension import PrimarySuspension, suspend
from flexwheel.model.units import omega_from_speed

H = 3
FREQS = np.array([37.0, 317.0, 1234.0, 2900.0, 5000.0])
TWO_PI = 2.0 * np.pi


@pytest.fixture(scope="module")
def undamped(coarse_wheelset):
    return suspend(coarse_wheelset, PrimarySuspension(vertical_damping=0.0))


@pytest.fixture(scope="module")
def damped(coarse_wheelset):
    return suspend(coarse_wheelset)


@pytest.fixture(scope="module")
def omega(coarse_wheelset):
    return omega_from_speed(300.0, coarse_wheelset.geometry.rolling_radius)


def contacts(model):
    return np.column_stack([contact_force(model, i) for i in range(len(model.geometry.contacts))])


def reduce(wheelset, omega, fmax=6000.0, **kw):
    m = wheelset.model
    kw.setdefault("cache", False)
    return red.reduce_wheelset(
        m, omega, range(H + 1), fmax, contact_vectors=contacts(m), gauge_points=m.geometry.gauges, **kw
    )


def direct(wheelset, omega, freqs, alpha=0.0, beta=0.0, frame="eulerian"):
    """(receptance (nf, nc, nc), gauge amplitudes (nf, ng, H+1, 2, nc)) by sparse solves of the real blocks (Eq. 34)
    with the suspension dampers and Rayleigh damping on the velocity of ``frame`` (fixed: W', rotating: W' + h
    Omega J W)."""
    m = wheelset.model
    n = m.n
    c = contacts(m)
    ng = len(m.geometry.gauges)
    alpha_w = np.zeros((len(freqs), c.shape[1], c.shape[1]), complex)
    gauges = np.zeros((len(freqs), ng, H + 1, 2, c.shape[1]), complex)
    for h in range(H + 1):
        Mb, Cb, Kb = m.real_blocks(h, omega, "eulerian")
        T = m.real_reduction(h)
        Cf = 2.0 * wheelset.damping if h == 0 else sp.block_diag([wheelset.damping, wheelset.damping])
        D = alpha * Mb + beta * m.real_stiffness(h, 0.0)
        K = Kb
        if frame == "lagrangian" and h:
            J = sp.block_array([[None, sp.eye_array(n)], [-sp.eye_array(n), None]])
            K = Kb + h * omega * (D @ J)
        b = red.contact_loads(c, h)
        E = red.gauge_rows(m, h, m.geometry.gauges)
        for i, f in enumerate(freqs):
            w = TWO_PI * f
            A = K + 1j * w * (Cb + Cf + D) - w * w * Mb
            X = T @ spla.spsolve(sp.csc_array(T.T @ A @ T), T.T @ b)
            alpha_w[i] += b.T @ X
            gauges[i, :, h] = np.einsum("gjw,wc->gjc", E, X)
    return alpha_w, gauges


def relative(a, b):
    """Largest |a - b| per frequency relative to |b_00|."""
    return np.abs(a - b).reshape(len(a), -1).max(axis=1) / np.abs(b[:, 0, 0])


# -- the basis ------------------------------------------------------------------------------------------------
def test_w_space_columns_are_the_complex_span_of_the_x_space_basis(undamped):
    """A static solve in x = D^-1 q (``x_force``, real and imaginary parts, ``w_field``) against the same load
    solved on the paper's real blocks K_h(0) (``real_reduction``), h = 0, 1, 2, a load on both W~ and W-; and the
    W-space basis of a harmonic is M-orthonormal for the undivided mass (2M at h = 0)."""
    m = undamped.model
    c = contacts(m)
    for h in (0, 1, 2):
        F = c[:, 0] if h == 0 else np.concatenate([c[:, 0], 0.3 * c[:, 1]])
        K = m.real_stiffness(h, 0.0)
        T = m.real_reduction(h)
        W = T @ spla.spsolve(sp.csc_array(T.T @ K @ T), T.T @ F)
        K0 = m.lagrangian(h, 0.0)[2]
        fx = red.x_force(m, h, F)
        if h == 0:
            s = spla.spsolve(sp.csc_array(K0), fx)
            mine = red.w_field(m, 0, s[:, None], np.array([np.sqrt(2.0)])) / 2.0  # K_0 = 2A
        else:
            V = np.column_stack([spla.spsolve(sp.csc_array(K0), fx.real), spla.spsolve(sp.csc_array(K0), fx.imag)])
            mine = red.w_field(m, h, V, np.array([1.0, 0.0, 0.0, 1.0]))
        assert np.abs(mine - W).max() <= 1e-8 * np.abs(W).max()
    b = red.harmonic_basis(m, 1, 3000.0, red.contact_loads(c, 1), cache=False)
    Phi = red.w_basis(m, 1, b.V)
    Mb = m.real_blocks(1, 0.0)[0]
    assert np.abs(Phi.T @ (Mb @ Phi) - np.eye(Phi.shape[1])).max() <= 1e-10
    assert Phi.shape[1] == 2 * b.V.shape[1] and b.n_static == 2


def test_static_correction_makes_the_static_receptance_exact(undamped):
    """At rest the basis holds K^-1 c of every contact, so the reduced model's static contact receptance
    R K~^-1 B + G and its static gauge strains equal the full model's (direct solves at 1e-6 Hz) to 1e-8, whatever
    the cut-off (300 Hz here: most of it is the residual), and the residual G is most of the static flexibility."""
    rw = reduce(undamped, 0.0, fmax=300.0)
    f0 = np.array([1e-6])
    a_full, g_full = direct(undamped, 0.0, f0)
    a_red = rw.receptance(f0)
    assert np.abs(a_red - a_full).max() <= 1e-8 * np.abs(a_full).max()
    nu = TWO_PI * f0
    for p in rw.parts:
        g = p.gauge_receptance(nu)[0]
        ref = g_full[0, :, p.h]
        assert np.abs(g - ref).max() <= 1e-8 * np.abs(g_full).max()
    G = sum(p.G for p in rw.parts)
    print("static receptance", a_full[0, 0, 0].real, "residual share", G[0, 0] / a_full[0, 0, 0].real)
    assert 0.0 < G[0, 0] < a_full[0, 0, 0].real


# -- at speed ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def full_undamped(undamped, omega):
    """The full fixed-frame solve the model's ``wheel_receptance`` is tested against (``harmonic_response``)."""
    m = undamped.model
    c = contacts(m)
    out = np.zeros((len(FREQS), 2, 2), complex)
    for k, f in enumerate(FREQS):
        nu = TWO_PI * f
        t = np.arange(48) / 48 / f
        for j in range(2):
            resp = harmonic_response(m, omega, H, [Tone(1.0, nu, 0.0, j)], frame="eulerian")
            W = resp.fixed_frame_displacement(t)[:, :, 0, :].sum(axis=1)
            u = W @ c
            out[k, :, j] = 2 * np.mean(u * np.exp(-1j * nu * t)[:, None], axis=0)
    return out


def test_receptance_at_speed_matches_the_full_solve_below_the_cut_off(undamped, omega, full_undamped):
    """300 km/h, H = 3, both contacts: the reduced model (modes below 6 kHz + h Omega / 2 pi, the static correction
    quasi-static) against the full fixed-frame solve. Quasi-statically exact, it departs as the frequency nears the
    first truncated modes (the residual's missing dynamic amplification, of order (f / f_truncated)^2): 1e-4 up
    to 300 Hz, 1e-3 at 1.2 kHz, 5e-3 at 2.9 kHz, 4 % at 5 kHz; doubling the cut-off halves the error at 2.9 and
    5 kHz."""
    e6 = relative(reduce(undamped, omega, 6000.0).receptance(FREQS), full_undamped)
    e12 = relative(reduce(undamped, omega, 12000.0).receptance(FREQS), full_undamped)
    print(
        "relative error, 6 kHz cut-off:", np.array2string(e6, precision=2), "12 kHz:", np.array2string(e12, precision=2)
    )
    assert (e6 <= [1e-6, 1e-4, 1e-3, 5e-3, 5e-2]).all()
    assert (e12[3:] <= 0.5 * e6[3:]).all()


@pytest.mark.parametrize("frame", ["lagrangian", "eulerian"])
def test_damping_in_either_frame_matches_direct_solves(damped, omega, frame):
    """The suspension's dampers and mass-proportional damping (alpha = 20 /s) on the velocity of either frame
    (rotating: the circulatory h Omega alpha M J in the stiffness), contact receptance and gauge strains (all
    harmonics, both contacts) against direct solves of the real blocks, as tight as undamped; the two frames'
    damping differ by more than the reduction's error. The gauges' sine part at speed (W- driven by the
    gyroscopic coupling, first order in nu Omega) misses the residual's share of that coupling (its velocity
    terms are dropped), 0.2 % of the h = 1 strain at low frequency; at 2.9 kHz the residual's missing dynamic
    amplification, (2.9 / 6.2)^2 of the residual's 6-10 % share of the strain, gives 2 %."""
    f = FREQS[:4]
    rw = reduce(damped, omega, 6000.0, suspension_damping=damped.damping, alpha=20.0, damping_frame=frame)
    a_full, g_full = direct(damped, omega, f, 20.0, 0.0, frame)
    err = relative(rw.receptance(f), a_full)
    nu = TWO_PI * f
    g_red = np.stack([p.gauge_receptance(nu) for p in rw.parts], axis=2)  # (nf, ng, H+1, 2, nc)
    g_err = np.abs(g_red - g_full).max(axis=(1, 2, 3, 4)) / np.abs(g_full[:, :, 1]).max(axis=(1, 2, 3))
    print(frame, "receptance", np.array2string(err, precision=2), "gauges", np.array2string(g_err, precision=2))
    assert (err <= [1e-6, 1e-4, 1e-3, 5e-3]).all()
    assert (g_err <= [4e-3, 4e-3, 2e-3, 3e-2]).all()
    other = direct(damped, omega, f[:2], 20.0, 0.0, "eulerian" if frame == "lagrangian" else "lagrangian")[0]
    assert (relative(other, a_full[:2]) > 10 * err[:2]).all()


def test_stiffness_proportional_damping_of_the_residual_is_left_out(damped, omega):
    """beta K acts on the modes exactly; the quasi-static residual carries none (massless and undamped), so the
    receptance misses i beta nu G of the residual flexibility: the error against the direct solve with beta = 2e-6 s
    is |beta nu G_00| within 10 % at 1.2 kHz, where it is ten times the undamped reduction's error (higher up the
    two add)."""
    f = FREQS[2:3]
    rw = reduce(damped, omega, 6000.0, suspension_damping=damped.damping, beta=2e-6, damping_frame="eulerian")
    a_full = direct(damped, omega, f, 0.0, 2e-6, "eulerian")[0]
    G = sum(p.G for p in rw.parts)
    miss = np.abs(rw.receptance(f) - a_full)[:, 0, 0]
    expected = 2e-6 * TWO_PI * f * G[0, 0]
    print("beta: missing", miss, "beta nu G", expected)
    np.testing.assert_allclose(miss, expected, rtol=0.1)


def test_static_vectors_stand_for_modes_well_above_the_cut_off(damped, omega):
    """The condensed static vectors' own frequencies (Rayleigh quotients of the residual) lie far above the cut-off
    (they are not dynamics and carry no step limit), and the retained modes' counts grow with the cut-off."""
    r6 = reduce(damped, omega, 6000.0)
    r9 = reduce(damped, omega, 9000.0)
    for p in r6.parts:
        assert p.static_frequencies_hz.min() > 2.0 * (6000.0 + p.h * omega / TWO_PI)
        assert p.basis.omega0.max() / TWO_PI <= 6000.0 + p.h * omega / TWO_PI
    assert all(r9.n_modes[h] > r6.n_modes[h] for h in r6.n_modes)
    assert r6.n_coordinates == r6.n_modes[0] + 2 * sum(v for h, v in r6.n_modes.items() if h)


# -- the cache ------------------------------------------------------------------------------------------------
def test_eigen_solve_is_cached_on_disk_and_reused(coarse_wheelset, damped, undamped, omega, tmp_path, monkeypatch):
    """The second reduction of the same model and cut-off reads every harmonic's basis from the cache (the same
    arrays); another model (no suspension damping does not change the matrices, a softer suspension does), another
    cut-off or other harmonics miss; a damaged entry is recomputed and replaced; $FLEXWHEEL_CACHE is the default
    folder; cache=False writes nothing."""
    a = reduce(damped, omega, cache=tmp_path)
    assert a.cache_hits == 0 and len(list((tmp_path / "reduction").glob("*.npz"))) == H + 1
    b = reduce(damped, omega, cache=tmp_path)
    assert b.cache_hits == H + 1
    for pa, pb in zip(a.parts, b.parts):
        assert np.array_equal(pa.basis.V, pb.basis.V) and np.array_equal(pa.K, pb.K)
    assert reduce(undamped, omega, cache=tmp_path).cache_hits == H + 1  # the dampers are not in the eigen-solve
    stiff = suspend(coarse_wheelset, PrimarySuspension(vertical_stiffness=2e6))
    assert reduce(stiff, omega, cache=tmp_path).cache_hits == 0
    assert reduce(damped, omega, 7000.0, cache=tmp_path).cache_hits == 0
    path = tmp_path / "reduction" / f"{a.parts[1].basis.key}.npz"
    path.write_bytes(b"not a cache entry")
    c = reduce(damped, omega, cache=tmp_path)  # the eigenvectors' signs may differ; the model does not
    assert c.cache_hits == H and not c.parts[1].basis.from_cache
    np.testing.assert_allclose(c.receptance(FREQS), a.receptance(FREQS), rtol=1e-7)  # eigsh tol 1e-8
    assert reduce(damped, omega, cache=tmp_path).cache_hits == H + 1
    monkeypatch.setenv("FLEXWHEEL_CACHE", str(tmp_path / "env"))
    assert red.cache_root() == tmp_path / "env" / "reduction"
    assert red.cache_root(False) is None
    reduce(damped, omega, 3000.0, cache=False)
    assert not (tmp_path / "env").exists()


# -- bad input ------------------------------------------------------------------------------------------------
def test_bad_input_is_refused_by_name(damped, omega):
    m = damped.model
    c = contacts(m)
    for kwargs, field in (
        (dict(fmax_hz=0.0), "fmax_hz"),
        (dict(fmax_hz=float("nan")), "fmax_hz"),
        (dict(damping_frame="rotating"), "damping_frame"),
        (dict(harmonics=[1, 1]), "harmonics"),
        (dict(harmonics=[]), "harmonics"),
        (dict(omega=float("inf")), "omega"),
    ):
        args = dict(model=m, omega=omega, harmonics=range(2), contact_vectors=c) | kwargs
        with pytest.raises(AnalysisError, match=f"^{field}:") as err:
            red.reduce_wheelset(**args)
        assert "\n" not in str(err.value)


def test_stress_stiffening_removes_the_rolling_divergence(undamped, omega):
    """Without the pre-stress the suspended wheelset's rigid rolling (h = 0) diverges: the reduced h = 0 system's
    growing eigenvalue (gyroscopic terms in, no dampers) is the full h = 0 system's (shift-invert about sqrt(-lambda)
    of K_0 - Omega^2 B's negative eigenvalue, which the gyroscopic coupling lowers by a few 1e-4) to 1e-4.
    Stress-stiffened at the speed (``prestress.stress_stiffened``:
    A + Omega^2 A_g, the operators of ``prestress=True``) every harmonic is stable (no eigenvalue right of
    1e-6 /s)."""
    damped = undamped
    M, W, K = damped.model.lumped().lagrangian(0, omega)  # h = 0: the frames coincide; W = -Omega G^
    lam = spla.eigsh(K, k=1, M=M, sigma=-2.0 * omega**2, which="LM", return_eigenvectors=False)[0]
    assert lam < 0
    # the full h = 0 system's growing root s of (s^2 M + s (-i W) + K) x = 0, real in x-space: M x'' - i W x' + K x,
    # as the first-order system of the real pair (x, y) = (Re, Im): [x; y]'' = -M^-1 (K [x; y] + W [y'; -x'])
    n = M.shape[0]
    Mi = sp.diags_array(1.0 / M.diagonal())
    Z = sp.csr_array((n, n))
    Kb = sp.block_array([[K, Z], [Z, K]])
    Wb = sp.block_array([[Z, W], [-W, Z]])
    Mib = sp.block_diag([Mi, Mi])
    A = sp.block_array([[None, sp.eye_array(2 * n)], [-(Mib @ Kb), -(Mib @ Wb)]], format="csc")
    growth = spla.eigs(A, k=2, sigma=np.sqrt(-lam), which="LM", return_eigenvectors=False)
    rate = float(growth.real[np.argmin(np.abs(growth - np.sqrt(-lam)))])
    rates = {}
    for name, ws in (("plain", damped), ("stiffened", replace(damped, model=stress_stiffened(damped.model, omega)))):
        rw = reduce(ws, omega, 6000.0)
        rates[name] = []
        for p in rw.parts:
            n = p.n_z
            A = np.block([[np.zeros((n, n)), np.eye(n)], [-p.K, -p.C]])
            rates[name].append(float(np.linalg.eigvals(A).real.max()))
    print("largest real part per harmonic", rates, "full:", rate, "sqrt(-lambda):", np.sqrt(-lam))
    assert rates["plain"][0] == pytest.approx(rate, rel=1e-4)
    assert max(rates["plain"][1:]) < 1e-6  # undamped: on the imaginary axis
    assert max(rates["stiffened"]) < 1e-6
    st = stress_stiffened(damped.model, omega)
    ref = with_prestress(damped.model)
    for h in (0, 1, 2):
        Ka = st.real_blocks(h, omega, "eulerian")[2]
        Kb = ref.real_blocks(h, omega, "eulerian", prestress=True)[2]
        assert abs(Ka - Kb).max() == 0.0


def test_a_basis_built_at_one_spin_serves_another(damped, omega):
    """The operators at 200 km/h on the basis built at 300 km/h (``bases=``: one set of coordinates z for a run at
    changing speed) against direct solves of the real blocks at 200 km/h, damped (the suspension's dampers, alpha =
    20 /s in the rotating frame): as accurate as a basis built at 200 km/h itself (its cut-off a little lower)."""
    kw = dict(suspension_damping=damped.damping, alpha=20.0, damping_frame="lagrangian")
    top = reduce(damped, omega, **kw)
    slow = omega * 200.0 / 300.0
    shared = reduce(damped, slow, bases={p.h: p.basis for p in top.parts}, **kw)
    own = reduce(damped, slow, **kw)
    ref, _ = direct(damped, slow, FREQS[:4], 20.0, 0.0, "lagrangian")
    e_shared = relative(shared.receptance(FREQS[:4]), ref)
    e_own = relative(own.receptance(FREQS[:4]), ref)
    print("shared basis:", np.array2string(e_shared, precision=2), "own:", np.array2string(e_own, precision=2))
    assert all(p.basis is top.parts[i].basis for i, p in enumerate(shared.parts))
    assert (e_shared <= [1e-6, 1e-4, 1e-3, 5e-3]).all()
    assert (e_shared <= 1.5 * e_own + 1e-9).all()
    with pytest.raises(AnalysisError, match="bases"):
        reduce(damped, slow, bases={0: top.parts[0].basis})
