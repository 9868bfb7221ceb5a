"""The bridge signals at a changing speed in the time domain (model/varying_speed.py): at constant speed against the
deconvolution's frequency-domain transfer (``reconstruction.BridgeTransfer``, another reduction: ``wheel_receptance``)
and against the frequency response of the record's own operators; the static line; a slow ramp against the
instantaneous transfer; the spin grid's convergence; the file read back by ``flexwheel reconstruct``'s reader; bad
input refused by name. The small two-disc test wheelset (387 dofs)."""

from __future__ import annotations

import numpy as np
import pytest
from test_reconstruction import SMALL

from flexwheel.model.errors import AnalysisError
from flexwheel.model.geometry import load_geometry
from flexwheel.model.instrumentation import bridge_layout
from flexwheel.model.reconstruction import BridgeTransfer, TransferSettings
from flexwheel.model.speed_profile import SpeedProfile
from flexwheel.model.system import assemble_model
from flexwheel.model.units import KMH
from flexwheel.model.varying_speed import (
    ForceSignal,
    gauge_points_of,
    operator_table,
    simulate,
    spin_grid,
    write_h5,
)

FS = 10000.0
# heavily damped on the clamps (alpha = 200 /s: every mode decays at >= 95 /s), so that the start from rest has died
# out to 1e-6 within 0.15 s and the steady response can be read off by a least-squares fit of its lines
CLAMPED = TransferSettings(support="clamped", prestress=False, mass="consistent", rayleigh=(200.0, 2e-6))
CLAMPED_STRESSED = TransferSettings(support="clamped", prestress=True, mass="consistent", rayleigh=(200.0, 2e-6))
# the default: suspended and pre-stressed; alpha = 2 /s on the rotating body (10 /s makes the bounce mode, below the
# spin, grow: refused below)
SUSPENDED = TransferSettings(rayleigh=(2.0, 2e-6))


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    p = tmp_path_factory.mktemp("geo") / "small.toml"
    p.write_text(SMALL)
    return assemble_model(load_geometry(p))


def spin(model, kmh):
    return kmh * KMH / model.geometry.rolling_radius


def transfer(model, kmh, settings):
    gp = gauge_points_of(model.geometry)
    return BridgeTransfer.build(model, spin(model, kmh), gp, bridge_layout(16), 1000.0, settings)


def lines(t, d, freqs_hz, drift=False):
    """Least-squares complex amplitudes (len(freqs), n_b) of e^{i 2 pi f t} in d (n, n_b), and the relative residual;
    drift: each line's amplitude linear in t about the window's centre (its slope fitted and left out)."""
    basis = [np.exp(2j * np.pi * f * t) for f in freqs_hz]
    if drift:
        basis += [(t - t.mean()) * b for b in basis]
    basis = np.column_stack(basis)
    coef = np.linalg.lstsq(basis, d, rcond=None)[0]
    return coef[: len(freqs_hz)], float(np.abs(d - basis @ coef).max() / np.abs(d).max())


def own_response(table, omega, nu):
    """(n_b, 2, n_c) the fixed-frame gauge amplitudes per contact force of the table's operators at one spin (a
    frequency-domain solve): Eg (K + i nu C - nu^2)^-1 B + Gg."""
    K, C, B = (table.at(k, omega) for k in ("K", "C", "B"))
    x = np.linalg.solve(K + 1j * nu * C - nu * nu * np.eye(len(K)), B + 0j)
    return np.einsum("gjz,zc->gjc", table.at("Eg", omega), x) + table.at("Gg", omega)


def test_constant_speed_tones_against_the_transfer(small):
    """200 km/h, 3 kN at 150 Hz on contact 0 and 2 kN at 700 Hz on contact 1, from rest, 0.25 s: after 0.15 s the
    demodulated signal of both bridges is the four lines +-150, +-700 Hz and the static line (residual < 1e-7).
    Against the frequency response of the record's own operators within 1e-6 (the integration, the channels and
    the demodulation); against ``BridgeTransfer`` (within 4e-6 of full sparse solves here) within 1e-3 in amplitude
    and phase. What is left is the condensed reduction's truncation: measured 2026-12-18, 3.6e-4 (amplitude) and
    3.3e-4 rad at the 16 kHz cut-off used, 3.0e-3 at 8 kHz and 4.8e-3 at 4 kHz (the static responses of the cut
    modes stand in without their mass)."""
    R = small.geometry.rolling_radius
    force = ForceSignal.tones([1e5, 0.9e5], [[(3e3, 150.0, 0.4)], [(2e3, 700.0, -1.0)]])
    rec = simulate(small, SpeedProfile.constant(200 * KMH, R), force, 0.25, FS, CLAMPED, fmax_hz=16000.0, cache=False)
    keep = rec.t >= 0.15
    freqs = [150.0, -150.0, 700.0, -700.0, 0.0]
    coef, resid = lines(rec.t[keep], rec.demodulated()[keep], freqs)
    assert resid < 1e-7
    # the expected lines: T(nu) A e^{i phi} / 2 at +nu, T(-nu) A e^{-i phi} / 2 at -nu, T(0) Q_static
    src = [(0, 3e3, 0.4), (0, 3e3, -0.4), (1, 2e3, -1.0), (1, 2e3, 1.0)]
    nu = 2 * np.pi * np.array(freqs)
    T = transfer(small, 200.0, CLAMPED)(nu)
    want = np.array([T[j, :, c] * a / 2 * np.exp(1j * ph) for j, (c, a, ph) in enumerate(src)] + [T[4] @ force.static])
    own = []
    for j, (c, a, ph) in enumerate(src):
        g = own_response(rec_table(rec, small), spin(small, 200.0), nu[j])[:, :, c]
        own.append(rec.beta1 * (g[:, 0] - 1j * g[:, 1]) * a / 2 * np.exp(1j * ph))
    own = np.array(own)
    r_own = coef[:4] / own
    print("own operators: max |ratio - 1|", np.abs(r_own - 1).max())
    assert np.abs(r_own - 1).max() < 1e-6
    ratio = coef / want
    amp, phase = np.abs(np.abs(ratio) - 1).max(axis=1), np.abs(np.angle(ratio)).max(axis=1)
    print("against BridgeTransfer: amplitude", amp, "phase", phase)
    assert (amp < 1e-3).all() and (phase < 1e-3).all()


def test_table_on_the_suspension_against_the_transfer(small):
    """The default wheelset: suspended, pre-stressed at each speed, alpha = 2 /s on the rotating body, the dampers;
    the table 180 - 200 km/h at the 8 kHz cut-off on the basis of 200 km/h. Its operators' frequency response at
    both ends (the basis' own spin and the other end) against ``BridgeTransfer`` built at that speed, +-40, +-150,
    +-700 Hz, both bridges and contacts: within 5e-3 of max |T| at each frequency (measured 2026-12-18 up to 3.8e-3
    at -40 Hz, 1.4e-3 at -150 Hz, 8e-4 at 700 Hz: the reductions' difference); the static line (the body's damping
    left out in both) within 1e-6 (measured 4e-7)."""
    lo, hi = spin(small, 180.0), spin(small, 200.0)
    table = operator_table(small, SUSPENDED, spin_grid(lo, hi), None, 8000.0, cache=False)
    nu = 2 * np.pi * np.array([40.0, -40.0, 150.0, -150.0, 700.0, -700.0])
    beta1 = bridge_layout(16).harmonic_factor(1)
    for kmh in (180.0, 200.0):
        tr = transfer(small, kmh, SUSPENDED)
        T = tr(nu)
        om = spin(small, kmh)
        for j, n in enumerate(nu):
            g = own_response(table, om, n)
            err = np.abs(beta1 * (g[:, 0] - 1j * g[:, 1]) - T[j]).max() / np.abs(T[j]).max()
            assert err < 5e-3, (kmh, n / 2 / np.pi, err)
        g = table.at("static", om)
        T0 = tr(np.array([0.0]))[0]
        assert np.abs(beta1 * (g[:, 0] - 1j * g[:, 1]) - T0).max() < 1e-6 * np.abs(T0).max()


def test_steady_start(small):
    """``start="steady"`` on the lightly damped default wheelset (suspended, pre-stressed, alpha = 2 /s: the slowest
    mode decays at 1.2 /s), 200 km/h, 150 and 700 Hz: the record is the lines from its first sample (fit residual
    < 1e-7) at the record's own operators' response (1e-6); from rest the start transient stays (residual > 1e-3)."""
    R = small.geometry.rolling_radius
    force = ForceSignal.tones([1e5, 0.9e5], [[(3e3, 150.0, 0.4)], [(2e3, 700.0, -1.0)]])
    const = SpeedProfile.constant(200 * KMH, R)
    freqs = [150.0, -150.0, 700.0, -700.0, 0.0]
    kw = dict(fmax_hz=4000.0, cache=False)
    rec = simulate(small, const, force, 0.05, FS, SUSPENDED, start="steady", **kw)
    coef, resid = lines(rec.t, rec.demodulated(), freqs)
    assert resid < 1e-7
    table = rec_table(rec, small)
    for j, (c, a, ph) in enumerate([(0, 3e3, 0.4), (0, 3e3, -0.4), (1, 2e3, -1.0), (1, 2e3, 1.0)]):
        g = own_response(table, spin(small, 200.0), 2 * np.pi * freqs[j])[:, :, c]
        own = rec.beta1 * (g[:, 0] - 1j * g[:, 1]) * a / 2 * np.exp(1j * ph)
        assert np.abs(coef[j] / own - 1).max() < 1e-6
    rest = simulate(small, const, force, 0.05, FS, SUSPENDED, **kw)
    assert lines(rest.t, rest.demodulated(), freqs)[1] > 1e-3


def test_deconvolution_of_a_steady_record(small):
    """The other direction: a periodic record (``start="steady"``, a random force on the lines of the 0.1 s record,
    20 Hz - 1 kHz, both wheels) at constant speed on the default wheelset, deconvolved unregularised by
    ``reconstruction.deconvolve`` with ``BridgeTransfer``: both forces within 3e-3 of their dynamic amplitude
    (measured 2026-12-18: 1.3e-3 and 1.4e-3, the reductions' difference at the 8 kHz cut-off, up to 4e-3 of max |T|
    near 40 Hz)."""
    from flexwheel.model.reconstruction import deconvolve

    R = small.geometry.rolling_radius
    force = ForceSignal.random([1e5, 0.9e5], [2e3, 1.5e3], 20.0, 1000.0, 0.1, seed=2)
    rec = simulate(
        small, SpeedProfile.constant(200 * KMH, R), force, 0.1, FS, SUSPENDED, fmax_hz=8000.0, start="steady"
    )
    dec = deconvolve(rec.t, rec.S1, rec.S2, transfer(small, 200.0, SUSPENDED), 1000.0, lam=0.0)
    dyn = np.abs(rec.Q - rec.Q.mean(axis=0)).max(axis=0)
    err = np.abs(dec.force - rec.Q).max(axis=0) / dyn
    print("deconvolution error / dynamic amplitude", err)
    assert (err < 3e-3).all()


_TABLES = {}


def rec_table(rec, model):
    """The record's own operators (the table ``simulate`` built, rebuilt here on the same grid)."""
    key = (tuple(rec.info["spins"]), rec.settings, rec.info["fmax_hz"])
    if key not in _TABLES:
        _TABLES[key] = operator_table(model, rec.settings, rec.info["spins"], None, rec.info["fmax_hz"], cache=False)
    return _TABLES[key]


def test_static_line(small):
    """The static force alone on the suspended, pre-stressed wheelset with the rotating body's damping (alpha = 2 /s):
    the demodulated signal is constant (within 1e-12: the spin is taken out exactly) and equals the static line of
    ``BridgeTransfer`` (nu = 0, the body's damping left out there too) within 1e-6 (measured 2e-8); on a ramp 200 ->
    180 km/h it follows the static line at the current speed within 1e-6 at both ends, which moves by 3e-5."""
    R = small.geometry.rolling_radius
    force = ForceSignal.tones([1e5, 0.9e5], [[], []])
    rec = simulate(small, SpeedProfile.constant(200 * KMH, R), force, 0.02, FS, SUSPENDED, fmax_hz=4000.0, cache=False)
    d = rec.demodulated()
    assert (np.ptp(np.abs(d - d[0]), axis=0) < 1e-12 * np.abs(d[0])).all()
    ref = transfer(small, 200.0, SUSPENDED)(np.array([0.0]))[0] @ force.static
    assert np.abs(d.mean(axis=0) / ref - 1).max() < 1e-6
    ramp = SpeedProfile(np.array([0.0, 0.02]), np.array([200.0, 180.0]) * KMH, R)
    rec = simulate(small, ramp, force, 0.021, FS, SUSPENDED, fmax_hz=4000.0, cache=False)
    d = rec.demodulated()
    end = transfer(small, 180.0, SUSPENDED)(np.array([0.0]))[0] @ force.static
    assert np.abs(d[0] / ref - 1).max() < 1e-6
    assert np.abs(d[200] / end - 1).max() < 1e-6
    assert np.abs(end / ref - 1).max() > 1e-5


def adiabatic(table, omega, omega_dot, nu, contact):
    """(zeroth, first order) of the line at +nu of the demodulated signal per unit line of the force at ``contact``,
    for a slowly changing spin: z = Z(t) e^{i nu t} with Z'' + (2 i nu + C) Z' + D Z = b, D = K + i nu C - nu^2:
    Z0 = D^-1 b, Z1 = -D^-1 (2 i nu + C) dZ0/dOmega Omega-dot (the response's lag behind the instantaneous
    transfer); the gauge rows at the current spin."""

    def z0(om):
        K, C, B = (table.at(k, om) for k in ("K", "C", "B"))
        return np.linalg.solve(K + 1j * nu * C - nu * nu * np.eye(len(K)), B[:, contact] + 0j)

    K, C = table.at("K", omega), table.at("C", omega)
    D = K + 1j * nu * C - nu * nu * np.eye(len(K))
    dz = (z0(omega + 1e-3) - z0(omega - 1e-3)) / 2e-3
    z1 = -np.linalg.solve(D, (2j * nu * np.eye(len(K)) + C) @ dz) * omega_dot
    Eg, Gg = table.at("Eg", omega), table.at("Gg", omega)

    def read(z, with_residual):
        g = Eg @ z + (Gg[:, :, contact] if with_residual else 0.0)
        return g[:, 0] - 1j * g[:, 1]

    return read(z0(omega), True), read(z1, False)


def test_slow_ramp_is_quasi_stationary(small):
    """200 -> 180 km/h over 1 s (braking at 5.6 m/s^2) from 0.1 s, clamped and pre-stressed at each speed, 3 kN at
    150 Hz on contact 0: the line at +150 Hz of the demodulated signal, fitted over 20 ms windows (each line's
    amplitude linear over the window: the static line's drift with the speed leaks into a fit of constant lines),
    follows the instantaneous transfer at the window's speed (``BridgeTransfer`` built at that speed) within 2e-3 in
    amplitude and phase (measured 1.1e-3: the reductions' difference at the 4 kHz cut-off) and the frequency
    response of the record's own operators at that speed within 1e-3. Measured 1.5e-4 during the ramp: the
    response's lag behind the changing transfer, which the first adiabatic correction (``adiabatic``) takes to
    3.5e-8 (bound 2e-6); after the ramp, at 180 km/h, 4e-7 (what is left of the lag 50 ms after the ramp's end).
    The transfer at the start speed misses it by 4.6 % (the speed change seen)."""
    R = small.geometry.rolling_radius
    ramp = SpeedProfile(np.array([0.1, 1.1]), np.array([200.0, 180.0]) * KMH, R)
    force = ForceSignal.tones([1e5, 0.9e5], [[(3e3, 150.0, 0.4)], []])
    rec = simulate(small, ramp, force, 1.2, FS, CLAMPED_STRESSED, fmax_hz=4000.0, cache=False)
    d = rec.demodulated()
    nu = 2 * np.pi * 150.0
    table = rec_table(rec, small)
    start = transfer(small, 200.0, CLAMPED_STRESSED)(np.array([nu]))[0, :, 0]
    omega_dot = -20.0 * KMH / R
    errs, own_errs, first_errs, moved = [], [], [], []
    for tc in (0.3, 0.6, 0.9, 1.15):
        win = np.abs(rec.t - tc) <= 0.01
        coef, _ = lines(rec.t[win], d[win], [150.0, -150.0, 0.0], drift=True)
        got = coef[0] / (3e3 / 2 * np.exp(0.4j))  # (n_b,)
        kmh = float(ramp.speed(tc)) / KMH
        T = transfer(small, kmh, CLAMPED_STRESSED)(np.array([nu]))[0, :, 0]
        zeroth, first = adiabatic(table, spin(small, kmh), omega_dot if tc < 1.1 else 0.0, nu, 0)
        own = rec.beta1 * zeroth
        errs.append(max(np.abs(np.abs(got / T) - 1).max(), np.abs(np.angle(got / T)).max()))
        own_errs.append(np.abs(got / own - 1).max())
        first_errs.append(np.abs(got / (own + rec.beta1 * first) - 1).max())
        moved.append(np.abs(got / start - 1).max())
    print("against the instantaneous transfer", np.round(errs, 6), "own", own_errs, "first order", first_errs)
    print("against the start speed's transfer", np.round(moved, 4))
    assert max(errs) < 2e-3
    assert max(own_errs) < 1e-3 and own_errs[-1] < 2e-6
    assert max(first_errs) < 2e-6
    assert moved[-1] > 5 * 2e-3


def test_grid_convergence(small):
    """The spin table's linear interpolation, 180 - 200 km/h (12.9 rad/s) on 2, 4 and 8 intervals (6.5, 3.2 and
    1.6 rad/s; the default spacing is 2 rad/s): each operator (K, C, B, Eg, Gg and the static gauge response) midway
    between the grid points against the one computed there (the next, halved grid) within 1e-6 of its scale at
    3.2 rad/s (measured 1e-8; the static response's 4e-7), falling 4x with the spacing halved (second order:
    within 0.2 - 0.3); the signals of a 200 -> 180 km/h ramp in 0.2 s (28 m/s^2) with a 150 Hz and a 700 Hz force
    change by less than 1e-6 of their dynamic amplitude from 3.2 to 1.6 rad/s."""
    R = small.geometry.rolling_radius
    lo, hi = spin(small, 180.0), spin(small, 200.0)
    tabs = [operator_table(small, CLAMPED, np.linspace(lo, hi, n + 1), None, 4000.0, cache=False) for n in (2, 4, 8)]
    interp_err = []
    for coarse, fine in zip(tabs[:-1], tabs[1:]):
        mid = fine.spins[1::2]
        e = {}
        for k in ("K", "C", "B", "Eg", "Gg", "static"):
            exact = getattr(fine, k)[1::2]
            e[k] = np.abs(coarse.at(k, mid) - exact).max() / np.abs(exact).max()
        interp_err.append(e)
    print("interpolation error at 6.5 and 3.2 rad/s", interp_err)
    for k in ("K", "B", "Eg", "Gg", "static"):  # C does not depend on the spin here (clamped, Rayleigh)
        assert interp_err[1][k] < 1e-6, k
        assert 0.2 < interp_err[1][k] / interp_err[0][k] < 0.3, k
    assert interp_err[1]["C"] < 1e-12
    ramp = SpeedProfile(np.array([0.0, 0.2]), np.array([200.0, 180.0]) * KMH, R)
    force = ForceSignal.tones([1e5, 0.9e5], [[(3e3, 150.0, 0.4)], [(2e3, 700.0, -1.0)]])
    recs = [simulate(small, ramp, force, 0.2, FS, CLAMPED, table=tb) for tb in tabs[1:]]
    dyn = np.abs(recs[1].S1 - recs[1].S1.mean(axis=0)).max()
    change = max(np.abs(recs[0].S1 - recs[1].S1).max(), np.abs(recs[0].S2 - recs[1].S2).max()) / dyn
    print("signal change on halving 3.2 -> 1.6 rad/s", change)
    assert change < 1e-6


def test_random_force():
    """The band-limited random force: lines k / T within the band, the dynamic rms as asked (to rounding: the lines
    are orthogonal over the record), the shape's amplitude ratio, reproducible by the seed."""
    T = 0.5
    f = ForceSignal.random([1e5, 9e4], [2e3, 1e3], 20.0, 1000.0, T, seed=3, shape=lambda x: 1.0 / x)
    assert f.freq_hz.shape == (2, 491) and np.allclose(f.freq_hz[0], np.arange(10, 501) / T)
    t = np.arange(5000) / 10000.0
    q = f.dynamic(t)
    assert np.sqrt(np.mean(q**2, axis=0)) == pytest.approx([2e3, 1e3], rel=1e-12)
    assert f.amplitude[0, 0] / f.amplitude[0, -1] == pytest.approx(np.sqrt(1000.0 / 20.0))
    assert np.allclose(f(t), f.static + q)
    g = ForceSignal.random([1e5, 9e4], [2e3, 1e3], 20.0, 1000.0, T, seed=3, shape=lambda x: 1.0 / x)
    assert np.array_equal(f.phase, g.phase)


def test_file_read_back_and_bad_input(small, tmp_path):
    """``write_h5`` read by ``scenarios.reconstruct.read_signals`` as a measurement (time, S1, S2, the true force,
    the attributes, the speed channel); bad input refused by name."""
    import h5py

    from flexwheel.scenarios.reconstruct import read_signals

    R = small.geometry.rolling_radius
    ramp = SpeedProfile(np.array([0.0, 0.05]), np.array([200.0, 190.0]) * KMH, R)
    force = ForceSignal.tones([1e5, 0.9e5], [[(3e3, 150.0, 0.4)], []])
    rec = simulate(small, ramp, force, 0.05, FS, CLAMPED, fmax_hz=2000.0, cache=False)
    path = tmp_path / "braking.h5"
    write_h5(rec, path)
    sig = read_signals(path)
    assert sig.kind == "measured" and sig.theta0 is None
    assert np.array_equal(sig.t, rec.t) and np.array_equal(sig.S1, rec.S1) and np.array_equal(sig.S2, rec.S2)
    assert np.array_equal(sig.true_force, rec.Q) and rec.Q.shape == (500, 2)
    assert np.allclose(sig.attrs["contact_points"], small.geometry.contacts)
    assert np.allclose(sig.attrs["gauge_points"], small.geometry.gauges[:2]) and int(sig.attrs["layout"]) == 16
    with h5py.File(path) as f:
        assert np.allclose(f["speed_kmh"][:], rec.speed / KMH) and f["speed_kmh"][0] == pytest.approx(200.0)
    const = SpeedProfile.constant(200 * KMH, R)
    bad = [
        ("loss_factor", lambda: simulate(small, const, force, 0.05, FS, TransferSettings(loss_factor=1e-3))),
        ("sample_rate_hz", lambda: simulate(small, const, force, 1.0, 300.0, CLAMPED)),
        ("fmax_hz", lambda: simulate(small, const, force, 0.05, FS, CLAMPED, fmax_hz=100.0)),
        ("force", lambda: simulate(small, const, ForceSignal.tones([1e5], [[]]), 0.05, FS, CLAMPED)),
        ("duration_s", lambda: simulate(small, const, force, 0.0, FS, CLAMPED)),
        ("profile rolling_radius", lambda: simulate(small, SpeedProfile.constant(55.0, 0.5), force, 0.05, FS, CLAMPED)),
        (
            "profile",
            lambda: simulate(
                small, SpeedProfile.constant(250 * KMH, R), force, 0.05, FS, CLAMPED, table=rec_table(rec, small)
            ),
        ),  # fmt: skip
        ("rayleigh", lambda: simulate(small, const, force, 0.05, FS, TransferSettings(rayleigh=(10.0, 2e-6)))),
        ("force freq_hz", lambda: ForceSignal.tones([1e5, 1e5], [[(1.0, -5.0, 0.0)], []])),
        ("spin_step", lambda: spin_grid(1.0, 2.0, 0.0)),
        ("start", lambda: simulate(small, const, force, 0.05, FS, CLAMPED, start="moving")),
    ]
    for name, call in bad:
        with pytest.raises(AnalysisError, match=f"^{name}"):
            call()
