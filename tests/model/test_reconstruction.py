"""Force reconstruction by deconvolution (model/reconstruction.py): the transfer against full sparse solves, the
inverse against bridge signals synthesised by an independent path (``response.harmonic_response`` and the bridge
channels of ``instrumentation``), the noise estimate and its propagation against a Monte Carlo, the spin from the
signal, the band errors in closed form, the layouts refused. The small two-disc test wheelset (387 dofs)."""

from __future__ import annotations

import numpy as np
import pytest

from flexwheel.model.errors import AnalysisError, LayoutError
from flexwheel.model.geometry import load_geometry
from flexwheel.model.instrumentation import bridge_channels, bridge_layout
from flexwheel.model.interaction import third_octave_centres
from flexwheel.model.reconstruction import (
    BridgeTransfer,
    TransferSettings,
    check_layout,
    deconvolve,
    spin_from_signal,
)
from flexwheel.model.reconstruction_bands import band_errors, band_power, noise_power
from flexwheel.model.response import Rayleigh, Tone, harmonic_response
from flexwheel.model.system import assemble_model


def small_geometry_text() -> str:
    """The small two-disc test wheelset of tests/scenarios/test_track_run.py (its SMALL geometry)."""
    from pathlib import Path

    src = (Path(__file__).parents[1] / "scenarios" / "test_track_run.py").read_text()
    ns: dict = {}
    exec(src[src.index("WHEEL = ") : src.index("P = 1.0e5")], ns)
    return ns["SMALL"]


SMALL = small_geometry_text()
OMEGA = 200 / 3.6 / 0.43
RAY = (10.0, 2e-6)
FS, N = 10000.0, 1000  # a 0.1 s record: lines every 10 Hz


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    p = tmp_path_factory.mktemp("geo") / "small.toml"
    p.write_text(SMALL)
    return assemble_model(load_geometry(p))


@pytest.fixture(scope="module")
def transfer(small):
    st = TransferSettings(support="clamped", prestress=False, mass="consistent", rayleigh=RAY)
    return BridgeTransfer.build(small, OMEGA, small.geometry.gauges, bridge_layout(16), 2000.0, st)


def test_transfer_against_full_solves(small, transfer):
    """T_gk(nu) = beta_1 E_gk(nu): E from the reduced fixed-frame solve against the full sparse rotating-frame
    solve of harmonic 1 (``harmonic_response``, a unit tone at contact k: e_1 = E(nu)/2 at Omega + nu and E(-nu)/2
    at Omega - nu), both gauges and both contacts, 30 Hz - 1.9 kHz, Rayleigh damping: within 2e-4 of max |T|."""
    nus = 2 * np.pi * np.array([30.0, 410.0, 1234.0, 1900.0])
    T = transfer(np.concatenate([nus, -nus]))
    beta1 = bridge_layout(16).harmonic_factor(1)
    for k in range(2):
        for j, nu in enumerate(nus):
            resp = harmonic_response(small, OMEGA, [1], [Tone(1.0, nu, contact=k)], damping=Rayleigh(*RAY))
            for g, p in enumerate(small.geometry.gauges):
                terms = dict(resp.strain_terms(p)[1])
                plus, minus = 2 * terms[OMEGA + nu], 2 * terms[OMEGA - nu]
                scale = max(abs(plus), abs(minus))
                assert abs(T[j, g, k] - beta1 * plus) < 2e-4 * abs(beta1) * scale, (k, j, g)
                assert abs(T[len(nus) + j, g, k] - beta1 * minus) < 2e-4 * abs(beta1) * scale, (k, j, g)


def synthetic(small, tones0, tones1, t):
    """S1, S2 (n, 2) of both bridges from the steady state of the tones (harmonic 1, the 16-gauge layout passes
    only it here) through the same channel code as a run (``instrumentation.bridge_channels``)."""
    tones = [Tone(a, 2 * np.pi * f, ph, contact=0) for a, f, ph in tones0]
    tones += [Tone(a, 2 * np.pi * f, ph, contact=1) for a, f, ph in tones1]
    resp = harmonic_response(small, OMEGA, [1], tones, damping=Rayleigh(*RAY))
    lay = bridge_layout(16)
    chans = [bridge_channels(resp.gauge_amplitudes(p, t), lay) for p in small.geometry.gauges]
    return np.column_stack([c[0] for c in chans]), np.column_stack([c[1] for c in chans])


def force_of(tones, t):
    return sum(a * np.cos(2 * np.pi * f * t + ph) for a, f, ph in tones)


TONES0 = [(1e5, 0.0, 0.0), (8e3, 40.0, 0.3), (3e3, 250.0, 1.0), (2e3, 730.0, -0.5), (1e3, 1510.0, 2.0)]
TONES1 = [(0.95e5, 0.0, 0.0), (6e3, 60.0, -1.2), (4e3, 330.0, 0.4), (1.5e3, 990.0, 1.5), (800.0, 1870.0, 0.1)]


@pytest.fixture(scope="module")
def record(small):
    t = np.arange(N) / FS
    S1, S2 = synthetic(small, TONES0, TONES1, t)
    return t, S1, S2, np.column_stack([force_of(TONES0, t), force_of(TONES1, t)])


def test_deconvolution_recovers_known_forces(record, transfer):
    """Periodic record (tones on the DFT lines), no noise: unregularised, both wheels' forces (static, 40 Hz -
    1.9 kHz, with the axle's cross-talk) within 1e-3 of their dynamic amplitude; the GCV choice within 1 %."""
    t, S1, S2, Q = record
    dyn = np.abs(Q - Q.mean(axis=0)).max()
    dec = deconvolve(t, S1, S2, transfer, 2000.0, lam=0.0)
    assert np.abs(dec.force - Q).max() < 1e-3 * dyn
    gcv = deconvolve(t, S1, S2, transfer, 2000.0)
    assert np.abs(gcv.force - Q).max() < 1e-2 * dyn
    assert gcv.sigma_sample < 1e-6 * np.sqrt(np.mean(S1**2))  # no noise: the residual outside the range is ~0


def test_noise_estimate_and_propagated_band(record, transfer):
    """White noise of a known std on every channel: the estimate from the residual outside the transfer's range
    within 5 %; the propagated std of the force (fixed lambda, a linear estimator) against the scatter of 40
    seeded reconstructions within 15 %; the +-2 sigma band holds the true force about 95 % of the time."""
    t, S1, S2, Q = record
    sigma = 0.01 * np.sqrt(np.mean(S1**2))
    clean = deconvolve(t, S1, S2, transfer, 2000.0, lam=1e-3)
    errs, est, cover = [], [], []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        n1, n2 = sigma * rng.standard_normal(S1.shape), sigma * rng.standard_normal(S2.shape)
        d = deconvolve(t, S1 + n1, S2 + n2, transfer, 2000.0, lam=1e-3)
        errs.append(d.force - clean.force)
        est.append(d.sigma_sample)
        cover.append(np.mean((Q >= d.lower) & (Q <= d.upper)))
    assert np.mean(est) == pytest.approx(sigma, rel=0.05)
    scatter = np.std(np.array(errs), axis=(0, 1))
    assert np.allclose(d.std, scatter, rtol=0.15), (d.std, scatter)
    assert 0.9 < np.mean(cover) <= 1.0


def test_noise_band_level_against_monte_carlo(record, transfer):
    """noise_db's numerator: the expected one-third-octave power of the propagated noise (``noise_power`` of the
    estimator's noise density through the Hann window's kernel) against the mean band power of the
    reconstruction's noise (estimate with noise less estimate without: a linear estimator at fixed lambda) over
    300 seeds (the mean's scatter 2-4 %), on the whole record and on a segment of it (800 of 1000 samples, as the
    valid samples are): within 15 % in the bands of 5 lines or more, 200 Hz - 2 kHz. The density varies from line
    to line here (the transfer's dips and peaks, lines every 10 Hz): taken smooth (sum_t w_t^2 S(f_j)), the
    prediction was 0.8 dB low at 200 Hz."""
    t, S1, S2, _ = record
    sigma = 0.01 * np.sqrt(np.mean(S1**2))
    clean = deconvolve(t, S1, S2, transfer, 2000.0, lam=1e-3)
    centres = third_octave_centres(200.0 * 10**-0.05, 2000.0 * 10**0.05)
    segments = (slice(0, N), slice(100, 900))
    powers = {g: [] for g in range(len(segments))}
    for seed in range(300):
        rng = np.random.default_rng(seed)
        n1, n2 = sigma * rng.standard_normal(S1.shape), sigma * rng.standard_normal(S2.shape)
        d = deconvolve(t, S1 + n1, S2 + n2, transfer, 2000.0, lam=1e-3)
        for g, seg in enumerate(segments):
            powers[g].append(band_power((d.force - clean.force)[seg], FS, centres)[0])
    for g, seg in enumerate(segments):
        n = seg.stop - seg.start
        mc = np.mean(powers[g], axis=0)  # (n_contacts, n_bands)
        sel = band_power(np.zeros(n), FS, centres)[1] >= 5
        assert sel.sum() >= 8
        for c in range(2):
            pred = noise_power(n, FS, centres, d.line_freq_hz, d.noise_density[:, c])
            assert np.allclose(pred[sel], mc[c][sel], rtol=0.15), (n, c, 10 * np.log10(pred[sel] / mc[c][sel]))


def test_spin_from_signal(record):
    """The once-per-revolution line gives Omega from a guess 3 % off so closely that the demodulation's phase drifts
    by less than 1e-3 rad over the record (0.1 s, the 40 and 60 Hz tones' lines four and six lines away)."""
    t, S1, S2, _ = record
    for guess in (0.97 * OMEGA, 1.03 * OMEGA):
        w, _ = spin_from_signal(t, S1, S2, guess)
        assert abs(w - OMEGA) * (t[-1] + t[1]) < 1e-3


def test_band_errors_closed_form():
    """A tone at a band centre, estimated 1.122 times too large: error 20 log10(1.122) dB, residual
    20 log10(0.122) dB, the true level 20 log10(A / sqrt 2) dB re 1 N; bands without lines are None."""
    fs, n = 8000.0, 8000
    t = np.arange(n) / fs
    q = 1e3 * np.cos(2 * np.pi * 100.0 * t)
    b = band_errors(q, 1.122 * q, fs, 50.0, 200.0)
    i = b["bands_hz"].index(100.0)
    assert b["error_db"][i] == pytest.approx(20 * np.log10(1.122), abs=1e-9)
    assert b["residual_db"][i] == pytest.approx(20 * np.log10(0.122), abs=1e-9)
    assert b["true_db"][i] == pytest.approx(20 * np.log10(1e3 / np.sqrt(2)), abs=0.01)
    short = band_errors(q[:400], q[:400], fs, 20.0, 200.0)  # 20 Hz lines: the 20-40 Hz bands hold < 2
    assert short["error_db"][0] is None


def test_layouts_and_requests_refused(small, record, transfer):
    """A layout passing another harmonic within H, one bridge for two contacts, a negative lambda: one line."""
    check_layout(bridge_layout(16), 10)
    check_layout(bridge_layout(4), 4)  # cancels the even harmonics and 3
    with pytest.raises(LayoutError, match=r"^layout: the 8-gauge bridge passes harmonic 7"):
        check_layout(bridge_layout(8), 8)
    t, S1, S2, _ = record
    with pytest.raises(AnalysisError, match=r"^bridges: 1 bridge\(s\) for 2 contacts"):
        deconvolve(t, S1[:, :1], S2[:, :1], transfer, 2000.0)
    with pytest.raises(AnalysisError, match=r"^lambda:"):
        deconvolve(t, S1, S2, transfer, 2000.0, lam=-1.0)
    with pytest.raises(AnalysisError, match=r"^support:"):
        TransferSettings(support="floating").check()


def test_damper_scale_scales_the_suspension_dampers(small):
    """``damper_scale``: the suspended wheelset's damping matrix (the axle boxes' dampers, fixed frame) is the
    default suspension's times the factor; and the transfer at the suspension's
    bounce resonance (the wheelset on its springs, 6.5 Hz, where the dampers set the peak) rises as they halve
    (measured 1.84 times; 2 for a peak that the dampers alone limit).
    Refused by name below 0."""
    from flexwheel.model.reconstruction import wheelset_for

    base = TransferSettings(prestress=False)
    half = TransferSettings(prestress=False, damper_scale=0.5)
    a, b = wheelset_for(small, base, OMEGA), wheelset_for(small, half, OMEGA)
    assert a.damping.nnz > 0
    assert abs(b.damping - 0.5 * a.damping).max() <= 1e-12 * abs(a.damping).max()
    nus = 2 * np.pi * np.linspace(2.0, 40.0, 77)
    ta = BridgeTransfer.build(small, OMEGA, small.geometry.gauges, bridge_layout(16), 500.0, base)
    tb = BridgeTransfer.build(small, OMEGA, small.geometry.gauges, bridge_layout(16), 500.0, half)
    pa, pb = np.abs(ta(nus)).max(axis=(1, 2)), np.abs(tb(nus)).max(axis=(1, 2))
    i = int(np.argmax(pa))
    assert 0 < i < len(nus) - 1  # the resonance inside the sweep
    print("bounce peak with the dampers halved / as they are:", pb.max() / pa.max(), "at", nus[i] / 2 / np.pi, "Hz")
    assert pb.max() > 1.3 * pa.max()
    with pytest.raises(AnalysisError, match="damper_scale"):
        TransferSettings(damper_scale=-1.0).check()
