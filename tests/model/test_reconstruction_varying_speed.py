"""The Kalman reconstruction at a changing speed (``reconstruction_kalman.varying_kalman`` through ``flexwheel
reconstruct``'s path, the speed from the file's channel) against a record of ``varying_speed`` (another code path:
the operators at the continuous spin, DOP853, a force of cosines) with the true force known. The small test
wheelset on its suspension, pre-stressed, Rayleigh alpha = 2 /s, beta = 2e-6 s."""

from __future__ import annotations

import numpy as np
import pytest
from test_reconstruction import SMALL

from flexwheel.model.geometry import load_geometry
from flexwheel.model.reconstruction import TransferSettings
from flexwheel.model.speed_profile import SpeedProfile
from flexwheel.model.system import assemble_model
from flexwheel.model.units import KMH
from flexwheel.model.varying_speed import ForceSignal, simulate, write_h5
from flexwheel.scenarios import reconstruct as rec

SETTINGS = TransferSettings(mass="consistent", loss_factor=0.0, rayleigh=(2.0, 2e-6))
T = 0.15


@pytest.fixture(scope="module")
def braking(tmp_path_factory):
    """200 -> 150 km/h in 0.15 s (93 m/s^2: far beyond braking, so that the model must follow), 100 kN + 8 kN rms
    (1 / f, 40 Hz - 1.5 kHz) a wheel, 10 kHz; the record's reduction to 8 kHz (at 4 kHz its own truncation leaves
    0.7 dB between it and the estimator's model at 800 Hz, at a constant speed as well)."""
    d = tmp_path_factory.mktemp("vs")
    (d / "small.toml").write_text(SMALL)
    model = assemble_model(load_geometry(d / "small.toml"))
    R = model.geometry.rolling_radius
    profile = SpeedProfile(np.array([0.0, T]), np.array([200.0, 150.0]) * KMH, R)
    force = ForceSignal.random([1e5, 1e5], 8e3, 40.0, 1500.0, T, seed=2, shape=lambda f: 1.0 / f)
    record = simulate(model, profile, force, T, 10000.0, SETTINGS, fmax_hz=8000.0, start="steady")
    write_h5(record, d / "braking.h5")
    return d


def run(d, hold: bool = False):
    req = rec.ReconstructRequest(
        speed_kmh=None, geometry=str(d / "small.toml"), method="kalman", mass="consistent", loss_factor=0.0,
        rayleigh=(2.0, 2e-6), follow_speed=not hold,
    )  # fmt: skip
    return rec.reconstruct(rec.read_signals(d / "braking.h5"), req)


def worst(res, lo=40.0, hi=1000.0):
    out = []
    for c in res.contacts:
        e = [abs(x) for b, x in zip(c["bands_hz"], c["error_db"]) if lo * 0.9 <= b <= hi * 1.1 and x is not None]
        out.append(max(e))
    return out


def test_the_model_follows_the_speed(braking):
    """No noise: the force's one-third-octave levels 40 Hz - 1 kHz within 0.5 dB at both wheels with the model
    following the speed; the same estimator with its model held at the mean speed (the angle still from the
    channel) is off by more than 1.5 dB. The noise the filter takes, chosen by the likelihood, is below the
    deconvolution's one-speed residual (which holds that model's error)."""
    follow = run(braking)
    held = run(braking, hold=True)
    w_follow, w_held = worst(follow), worst(held)
    print("worst band error, following:", w_follow, "held at the mean speed:", w_held)
    assert follow.settings["kalman_spins"] > 10 and held.settings["kalman_spins"] == 1
    assert max(w_follow) <= 0.5
    assert min(w_held) > 1.5
    assert follow.settings["kalman_noise_per_sample"] < 0.5 * follow.settings["noise_per_sample"]
    assert 0.8 < np.mean((follow.true_force >= follow.lower) & (follow.true_force <= follow.upper))


def test_the_speed_from_the_bridges_alone(braking):
    """The same record without its speed channel, --speed-kmh 175 (the mean, as a guess): the bridges'
    once-per-revolution line gives the constant deceleration (``chirp_from_signal``: the start spin to 1e-5, the
    rate to 1e-4), the Kalman model follows it as from the channel (the force within 2 % of the dynamic force's
    std of the channel's reconstruction; measured 0.65 %, worst band 0.22 / 0.14 dB as with the channel), and the
    deconvolution, which takes one speed, refuses the record by name."""
    import h5py

    from flexwheel.model.errors import AnalysisError

    src, dst = braking / "braking.h5", braking / "no_channel.h5"
    with h5py.File(src) as f, h5py.File(dst, "w") as g:
        for k in ("time", "bridge/S1", "bridge/S2", "loads/Q"):
            g[k] = f[k][:]
        for k, v in f.attrs.items():
            g.attrs[k] = v
        v_true = f["speed_kmh"][:]
    req = rec.ReconstructRequest(
        speed_kmh=175.0, geometry=str(braking / "small.toml"), method="kalman", mass="consistent", loss_factor=0.0,
        rayleigh=(2.0, 2e-6),
    )  # fmt: skip
    sig = rec.read_signals(dst)
    geo = rec._geometry(req, sig)
    profile, source = rec.speed_of(req, sig, geo)
    assert source == "bridges"
    t = sig.t - sig.t[0]
    np.testing.assert_allclose(profile.speed(t) / KMH, v_true, rtol=1e-4)
    bridges = rec.reconstruct(sig, req)
    channel = run(braking)
    assert bridges.settings["speed_from"] == "bridges" and channel.settings["speed_from"] == "channel"
    v = channel.valid & bridges.valid
    scale = np.std(channel.true_force[v], axis=0).min()
    assert np.abs(bridges.force[v] - channel.force[v]).max() < 0.02 * scale
    with pytest.raises(AnalysisError, match=r"speed: the bridges' line shows the speed changing from 150 to 200 km/h"):
        rec.reconstruct(rec.read_signals(dst), rec.ReconstructRequest(**{**req.__dict__, "method": "deconvolution"}))
