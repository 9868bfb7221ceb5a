"""The joint input-state estimator (model/reconstruction_kalman.py): its discrete model against the deconvolution's
transfer (two reductions of the same wheelset: ``reduction``'s condensed basis, ``wheel_receptance``'s), the
discretisation against the continuous model, and the forces of tones synthesised by ``response.harmonic_response``
recovered. The small two-disc test wheelset, clamped, Rayleigh damping."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from test_reconstruction import FS, OMEGA, RAY, SMALL, TONES0, TONES1, force_of, synthetic

from flexwheel.model.geometry import load_geometry
from flexwheel.model.instrumentation import bridge_layout
from flexwheel.model.reconstruction import BridgeTransfer, TransferSettings, deconvolve
from flexwheel.model.reconstruction_kalman import discretise, kalman_estimate, reduced_harmonic_1
from flexwheel.model.system import assemble_model


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    p = tmp_path_factory.mktemp("geo") / "small.toml"
    p.write_text(SMALL)
    model = assemble_model(load_geometry(p))
    st = TransferSettings(support="clamped", prestress=False, mass="consistent", rayleigh=RAY)
    tr = BridgeTransfer.build(model, OMEGA, model.geometry.gauges, bridge_layout(16), 2000.0, st)
    part = reduced_harmonic_1(model, st, OMEGA, model.geometry.gauges, 2.0 * tr.f_cut_hz)
    return model, tr, part


def test_model_against_the_transfer(setup):
    """beta_1 (e~ - i e-) of the condensed reduced harmonic 1 per contact force equals T(nu) and, conjugated, T(-nu)
    within 0.5 % of max |T| from 0 to 1.5 kHz, both gauges, both contacts (the two reductions differ: the condensed
    statics against the kept Krylov vectors; at the deconvolution's own cut-off the condensed one is 8 % off at
    1.5 kHz, so the estimator takes twice it)."""
    model, tr, part = setup
    nu = 2 * np.pi * np.array([0.0, 35.0, 220.0, 640.0, 1500.0])
    T, Tm = tr(nu), tr(-nu)
    g = part.gauge_receptance(nu)
    Tk = tr.beta1 * (g[:, :, 0, :] - 1j * g[:, :, 1, :])
    Tkm = tr.beta1 * (np.conj(g[:, :, 0, :]) - 1j * np.conj(g[:, :, 1, :]))
    scale = np.abs(T).max()
    assert np.abs(T - Tk).max() < 0.005 * scale
    assert np.abs(Tm - Tkm).max() < 0.005 * scale


def test_discretisation_is_exact_for_a_held_force(setup):
    """Phi of [z, z', Q] over dt against the continuous system integrated with a held force (scipy's solve_ivp at
    1e-10): the state after one step within 1e-7 of its scale; Q is held (its row of Phi the identity)."""
    from scipy.integrate import solve_ivp

    _, tr, part = setup
    dt = 1.0 / FS
    km = discretise(part, tr.beta1, dt)
    nz = km.n_z
    rng = np.random.default_rng(3)
    s0 = np.concatenate([1e-6 * rng.standard_normal(2 * nz), [1e4, -5e3]])

    def rhs(_, s):
        z, v, q = s[:nz], s[nz : 2 * nz], s[2 * nz :]
        return np.concatenate([v, -part.K @ z - part.C @ v + part.B @ q, np.zeros(2)])

    ref = solve_ivp(rhs, (0, dt), s0, rtol=1e-12, atol=1e-16, method="DOP853").y[:, -1]
    out = km.Phi @ s0
    assert np.abs(out[: 2 * nz] - ref[: 2 * nz]).max() < 1e-7 * np.abs(ref[: 2 * nz]).max()
    assert np.allclose(km.Phi[2 * nz :], np.eye(km.n_s)[2 * nz :], atol=1e-14)
    assert np.allclose(sla.eigvals(km.Gw[:, :, 0]).real.min(), 0, atol=1e-6 * np.abs(km.Gw[:, :, 0]).max())


def test_tones_recovered(setup):
    """Bridge signals of known tones (both wheels, 40 Hz - 1.9 kHz, from ``harmonic_response``) with 0.5 % noise:
    the record starts on the steady vibration (the diffuse start takes it); the tones of 40 and 60 Hz within 1 % of
    their amplitude, 250 - 730 Hz within 4 %; above 800 Hz the random-walk input with the likelihood's q attenuates
    (measured 2026-12-18: 0.89 at 990 Hz, 0.62 and 0.82 at 1.5 and 1.9 kHz; with q ten times larger 0.92 - 1.00)."""
    model, tr, part = setup
    n = 2000
    t = np.arange(n) / FS
    S1, S2 = synthetic(model, TONES0, TONES1, t)
    rng = np.random.default_rng(0)
    sig = 0.005 * np.sqrt(np.mean(S1**2))
    S1, S2 = S1 + sig * rng.standard_normal(S1.shape), S2 + sig * rng.standard_normal(S2.shape)
    Q = np.column_stack([force_of(TONES0, t), force_of(TONES1, t)])
    dec = deconvolve(t, S1, S2, tr, 2000.0)
    km = discretise(part, tr.beta1, 1.0 / FS)
    q_ref = float(np.mean(np.diff(dec.force, axis=0) ** 2)) * FS
    est = kalman_estimate(t, S1, S2, km, tr.beta1, OMEGA, 0.0, dec.sigma_sample, Q.mean(axis=0), q_ref)
    keep = slice(200, None)
    tt = t[keep]
    for c, tones in enumerate((TONES0, TONES1)):
        for a, f, _ph in tones[1:]:
            basis = np.column_stack([np.cos(2 * np.pi * f * tt), np.sin(2 * np.pi * f * tt)])
            coef = np.linalg.lstsq(basis, est.force[keep, c] - est.force[keep, c].mean(), rcond=None)[0]
            ratio = np.hypot(*coef) / a
            if f < 100:
                assert ratio == pytest.approx(1.0, abs=0.01), (c, f)
            elif f < 800:
                assert ratio == pytest.approx(1.0, abs=0.04), (c, f)
            else:
                assert 0.5 < ratio < 0.95, (c, f, ratio)


def test_changing_speed_path_at_one_speed_is_the_constant_one(setup):
    """The filter and smoother for a changing speed (each step's model, the smoother's gains recomputed from
    checkpoints every 37 steps, the smoothed covariance run backwards) at a constant speed (a one-spin grid)
    against the constant path (its gains kept; the steady state after): the same likelihood and smoothed force to
    1e-9 on a record shorter than the constant path's stored gains, the time-varying band at mid-record within 2 %
    of the steady one, and the checkpointed smoother equal to one holding every gain."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):  # small dense products (as kalman_estimate runs them)
        _one_speed_paths(*setup)


def _one_speed_paths(model, tr, part):
    from flexwheel.model.reconstruction import demodulate
    from flexwheel.model.reconstruction_kalman import (
        VaryingKalman,
        _scaled,
        _smoothed_covariance,
        grid_weights,
        run_filter,
        run_filter_varying,
        scaled_varying,
        smooth,
        smooth_varying,
    )

    n = 500
    t = np.arange(n) / FS
    S1, S2 = synthetic(model, TONES0, TONES1, t)
    rng = np.random.default_rng(1)
    sig = 0.005 * np.sqrt(np.mean(S1**2))
    S1, S2 = S1 + sig * rng.standard_normal(S1.shape), S2 + sig * rng.standard_normal(S2.shape)
    km = discretise(part, tr.beta1, 1.0 / FS)
    spins = np.array([OMEGA])
    at = grid_weights(spins, np.full(n, OMEGA))
    vk = VaryingKalman([km], spins, at, at)
    d = demodulate(t, S1, S2, OMEGA, 0.0)
    d = d - d.mean(axis=0)
    y = np.concatenate([d.real, d.imag], axis=1) / sig
    q = 4e9
    qi = slice(2 * km.n_z, 2 * km.n_z + 2)
    Phs, Hs, Qs, scale = _scaled(km, q, sig**2)
    one = run_filter(Phs, Hs, Qs, y, 50)
    ss1 = smooth(one)
    std1 = np.sqrt(np.diag(_smoothed_covariance(one.P, one.Pf, one.J))[qi])
    sysv, scale2 = scaled_varying(vk, q, sig**2)
    np.testing.assert_array_equal(scale, scale2)
    two = run_filter_varying(sysv, y, 50, every=37)
    assert two.loglik == pytest.approx(one.loglik, rel=1e-12)
    ss2, std2 = smooth_varying(two, sysv, qi)
    assert np.abs(ss1[:, qi] - ss2[:, qi]).max() < 1e-9 * np.abs(ss1[:, qi]).max()
    np.testing.assert_allclose(std2[n // 2], std1, rtol=0.02)
    ss3, std3 = smooth_varying(run_filter_varying(sysv, y, 50, every=n), sysv, qi)
    assert np.abs(ss2 - ss3).max() < 1e-10 * np.abs(ss3).max()
    assert np.abs(std2 - std3).max() < 1e-10 * np.abs(std3).max()
