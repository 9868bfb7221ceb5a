"""flexwheel reconstruct: outputs of a simulate result, the same forces from its channels as a CSV without the angle,
and the bad inputs (missing channels, a sample rate too low, mismatched layout, speed, geometry, an unknown method)
refused in one line naming the field, exit 2. A 0.1 s prescribed random-load run of the small test wheelset."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from flexwheel.cli import main
from flexwheel.scenarios import reconstruct as rec


def small_geometry_text() -> str:
    src = (Path(__file__).parents[1] / "scenarios" / "test_track_run.py").read_text()
    ns: dict = {}
    exec(src[src.index("WHEEL = ") : src.index("P = 1.0e5")], ns)
    return ns["SMALL"]


SCENARIO = """name = "rec"
[model]
geometry = "{geo}"
harmonics = 2
[motion]
speed_kmh = 200.0
duration_s = 0.1
[integration]
initial = "static"
damping = {{ type = "rayleigh", alpha = 10.0, beta = 2e-6 }}
[[load]]
contact = 0
vertical = {{ type = "stochastic", mean = 100e3, band_hz = [5.0, 2000.0], seed = 1, n_lines = 512, \
psd = {{ kind = "flat", rms = 10e3 }} }}
[[load]]
contact = 1
vertical = {{ type = "stochastic", mean = 100e3, band_hz = [5.0, 2000.0], seed = 2, n_lines = 512, \
psd = {{ kind = "flat", rms = 10e3 }} }}
[outputs]
sample_rate_hz = 10000.0
layout = 16
rerun = false
[run]
backend = "warp"
device = "cpu"
"""


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    (d / "small.toml").write_text(small_geometry_text())
    (d / "s.toml").write_text(SCENARIO.format(geo=d / "small.toml"))
    assert main(["simulate", str(d / "s.toml"), "--out", str(d / "run")]) == 0
    return d


def test_outputs_of_a_run(run, capsys):
    """reconstruction.h5 (time, force, band, valid, settings as attributes) and summary.json with the band errors of
    the reconstruction and of Qm per contact; the band brackets the force; the table printed. The model takes the
    run's support (clamped, prescribed loads) and mass (lumped, as the explicit step) without being told."""
    out = run / "out"
    png = run / "r.png"
    rc = main(["reconstruct", str(run / "run" / "results.h5"), "--speed-kmh", "200",
               "--noise-rms", "0.01", "--out", str(out), "--png", str(png)])  # fmt: skip
    assert rc == 0
    assert "deconvolution at 200 km/h" in capsys.readouterr().out
    with h5py.File(out / "reconstruction.h5") as f:
        t, F, lo, hi = f["time"][:], f["force"][:], f["force_lower"][:], f["force_upper"][:]
        assert F.shape == (len(t), 2) and lo.shape == hi.shape == F.shape and f["valid"][:].any()
        assert np.all(lo < F) and np.all(F < hi)
        assert f.attrs["lambda_rule"] == "GCV" and f.attrs["noise_added_rms"] == 0.01
        assert f.attrs["support"] == "clamped" and f.attrs["mass"] == "lumped"
    s = json.loads((out / "summary.json").read_text())
    assert len(s["contacts"]) == 2
    for c in s["contacts"]:
        assert {"bands_hz", "error_db", "qm_error_db", "residual_db"} <= set(c)
        assert len(c["bands_hz"]) == len(c["error_db"]) == len(c["qm_error_db"])
    assert png.stat().st_size > 10_000


def test_measured_csv_without_angle(run, tmp_path):
    """The run's channels as a CSV (time, S1_b, S2_b, Q_c), no angle: channel 1's angle from the static line; the
    forces agree with the run's reconstruction within 1 % of the dynamic force's std over the valid samples."""
    with h5py.File(run / "run" / "results.h5") as f:
        t, S1, S2, Q = f["time"][:-1], f["bridge/S1"][:-1], f["bridge/S2"][:-1], f["loads/Q"][:-1]
    p = tmp_path / "m.csv"
    with open(p, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", "S1_0", "S2_0", "S1_1", "S2_1", "Q_0", "Q_1"])
        for row in zip(t, S1[:, 0], S2[:, 0], S1[:, 1], S2[:, 1], Q[:, 0], Q[:, 1]):
            w.writerow([repr(float(v)) for v in row])
    args = ["--speed-kmh", "200", "--geometry", str(run / "small.toml"), "--support", "clamped", "--mass", "lumped"]
    args += ["--loss-factor", "0", "--rayleigh", "10,2e-6"]
    assert main(["reconstruct", str(run / "run" / "results.h5"), *args, "--out", str(tmp_path / "a")]) == 0
    assert main(["reconstruct", str(p), *args, "--out", str(tmp_path / "b")]) == 0
    with h5py.File(tmp_path / "a" / "reconstruction.h5") as fa, h5py.File(tmp_path / "b" / "reconstruction.h5") as fb:
        v = fa["valid"][:]
        Fa, Fb = fa["force"][:], fb["force"][:]
        n = len(Fb)
        assert np.abs(Fa[:n][v[:n]] - Fb[v[:n]]).max() < 0.01 * np.std(Q, axis=0).min()
        assert abs(fb.attrs["theta0_rad"]) < 1e-2
    s = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert len(s["contacts"]) == 2 and "qm_error_db" not in s["contacts"][0]  # a true force, no Qm in a CSV


def channels_csv(run, path, speed_kmh=None) -> Path:
    """The run's channels as a measured CSV (time, S1_b, S2_b), with a speed_kmh column where given (n,)."""
    with h5py.File(run / "run" / "results.h5") as f:
        t, S1, S2 = f["time"][:-1], f["bridge/S1"][:-1], f["bridge/S2"][:-1]
    cols = [t, S1[:, 0], S2[:, 0], S1[:, 1], S2[:, 1]]
    head = ["time", "S1_0", "S2_0", "S1_1", "S2_1"]
    if speed_kmh is not None:
        cols.append(np.broadcast_to(speed_kmh, t.shape))
        head.append("speed_kmh")
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        w.writerows(np.column_stack(cols).tolist())
    return path


def test_a_constant_speed_channel_is_the_given_speed(run, tmp_path):
    """A speed_kmh column of 200 km/h (the speed 0.3 % off, as a worn wheel's speedometer reads) in place of
    --speed-kmh: the angle and the model's speed from the channel times the factor the once-per-revolution line
    gives, against the spin from that line alone and the model at the given speed; the forces within 1e-3 of the
    dynamic force's std (measured 1e-5; without the factor on the model's speed 1.4e-2)."""
    args = ["--geometry", str(run / "small.toml"), "--support", "clamped", "--mass", "lumped"]
    args += ["--loss-factor", "0", "--rayleigh", "10,2e-6"]
    a = channels_csv(run, tmp_path / "a.csv")
    b = channels_csv(run, tmp_path / "b.csv", speed_kmh=200.0 * 1.003)
    assert main(["reconstruct", str(a), "--speed-kmh", "200", *args, "--out", str(tmp_path / "a")]) == 0
    assert main(["reconstruct", str(b), *args, "--out", str(tmp_path / "b")]) == 0
    with h5py.File(tmp_path / "a" / "reconstruction.h5") as fa, h5py.File(tmp_path / "b" / "reconstruction.h5") as fb:
        v = fa["valid"][:]
        Fa, Fb = fa["force"][:], fb["force"][:]
        assert fb.attrs["speed_from"] == "channel" and fa.attrs["speed_from"] == "given"
        assert fb.attrs["spin_from_signal_rad_s"] == pytest.approx(fa.attrs["spin_from_signal_rad_s"], rel=1e-7)
        assert np.abs(Fa[v] - Fb[v]).max() < 1e-3 * np.std(Fa[v], axis=0).min()


def ramp(run, tmp_path):
    n = len(h5py.File(run / "run" / "results.h5")["time"]) - 1
    return [str(channels_csv(run, tmp_path / "ramp.csv", np.linspace(200.0, 190.0, n)))]


def zero_speed(run, tmp_path):
    n = len(h5py.File(run / "run" / "results.h5")["time"]) - 1
    return [str(channels_csv(run, tmp_path / "zero.csv", np.linspace(200.0, 0.0, n)))]


def no_speed(run, tmp_path):
    return [str(channels_csv(run, tmp_path / "none.csv"))]


def missing_channel(run, tmp_path):
    p = tmp_path / "no_s2.h5"
    with h5py.File(run / "run" / "results.h5") as f, h5py.File(p, "w") as g:
        g["time"] = f["time"][:]
        g["bridge/S1"] = f["bridge/S1"][:]
    return [str(p)]


def low_rate(run, tmp_path):
    with h5py.File(run / "run" / "results.h5") as f:
        S1, S2 = f["bridge/S1"][::4], f["bridge/S2"][::4]
    p = tmp_path / "low.csv"
    with open(p, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["S1_0", "S2_0", "S1_1", "S2_1"])
        w.writerows(np.column_stack([S1[:, 0], S2[:, 0], S1[:, 1], S2[:, 1]]).tolist())
    return [str(p), "--sample-rate-hz", "2500", "--geometry", str(run / "small.toml")]


def one_channel_csv(run, tmp_path):
    p = tmp_path / "one.csv"
    p.write_text("time,S1_0\n0,1\n1e-4,2\n")
    return [str(p)]


@pytest.mark.parametrize(
    "make, extra, message",
    [
        (missing_channel, [], r"bridge/S2: missing in .*no_s2.h5"),
        (low_rate, [], r"sample_rate_hz: 2500 Hz is too low for fmax 2000 Hz at 200 km/h"),
        (one_channel_csv, [], r"S2_0: missing in .*one.csv"),
        (None, ["--layout", "8"], r"layout: 8 gauges asked but the run's bridges have 16"),
        (None, ["--speed-kmh", "230"], r"speed-kmh: 230 km/h but the run in .* is at 200 km/h"),
        (None, ["--method", "wiener"], r"method: expected deconvolution or kalman, got 'wiener'"),
        (None, ["--geometry", "default"], r"geometry: its contact points .* differ from the run's"),
        (None, ["--fmax-hz", "6000"], r"sample_rate_hz: .* too low for fmax 6000 Hz"),
        (None, ["--noise-rms", "-1"], r"noise-rms: must be >= 0"),
        (None, ["--rayleigh", "10"], r"rayleigh: expected ALPHA,BETA"),
        (ramp, ["--speed-kmh"], r"speed_kmh: the speed changing from 190 to 200 km/h .* use --method kalman"),
        (ramp, ["--speed-kmh", "250"], r"speed-kmh: 250 km/h but the speed channel of .* has a mean of 195 km/h"),
        (zero_speed, ["--speed-kmh", "--method", "kalman"], r"speed_kmh: .* not a finite value > 0 km/h"),
        (no_speed, ["--speed-kmh"], r"speed-kmh: give the running speed \(.*none.csv has no speed_kmh channel\)"),
    ],
)
def test_bad_input_one_line(run, tmp_path, capsys, make, extra, message):
    src = make(run, tmp_path) if make else [str(run / "run" / "results.h5")]
    args = ["reconstruct", *src, "--speed-kmh", "200", "--out", str(tmp_path / "o")]
    if "--speed-kmh" in extra:  # the case's own speed, or (the flag alone) none
        args = ["reconstruct", *src, "--out", str(tmp_path / "o")]
        extra = (
            [e for e in extra if e != "--speed-kmh"]
            if extra[-1] == "--speed-kmh" or extra[1].startswith("-")
            else extra
        )
    if make in (ramp, zero_speed, no_speed):
        args += ["--geometry", str(run / "small.toml")]
    assert main(args + extra) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    import re

    assert re.search(message, err), err
    assert not (tmp_path / "o").exists()


# -- fuzzed measured files: read and checked, or refused in one line naming the field, never a traceback --------
def _mutated_csv(base: str, data, op) -> bytes:
    from hypothesis import strategies as st

    lines = base.splitlines()
    if op == "cell":
        i = data.draw(st.integers(0, len(lines) - 1))
        cells = lines[i].split(",")
        j = data.draw(st.integers(0, len(cells) - 1))
        cells[j] = data.draw(st.sampled_from(["", "nan", "inf", "-1", "0", "x", "1e400", "S1_0", "speed_kmh", "3,4"]))
        lines[i] = ",".join(cells)
    elif op == "column":  # a column dropped or renamed
        cells = lines[0].split(",")
        j = data.draw(st.integers(0, len(cells) - 1))
        new = data.draw(st.sampled_from([None, "S1_2", "Q_0", "time", "speed_kmh", "S2_0"]))
        keep = [k for k in range(len(cells)) if new is not None or k != j]
        if new is not None:
            cells[j] = new
        lines = [
            ",".join(r.split(",")[k] for k in keep if k < len(r.split(","))) for r in [",".join(cells)] + lines[1:]
        ]
    elif op == "rows":
        lines = lines[: data.draw(st.integers(0, len(lines)))]
    else:  # bytes
        text = "\n".join(lines).encode()
        at = data.draw(st.integers(0, len(text)))
        return text[:at] + data.draw(st.binary(min_size=1, max_size=8)) + text[at:]
    return ("\n".join(lines) + "\n").encode()


@pytest.fixture(scope="module")
def base_csv(run, tmp_path_factory):
    with h5py.File(run / "run" / "results.h5") as f:
        t, S1, S2 = f["time"][:-1:4], f["bridge/S1"][:-1:4], f["bridge/S2"][:-1:4]  # 2.5 kHz: fmax 1 kHz below
    v = np.linspace(200.0, 199.0, len(t))
    rows = ["time,S1_0,S2_0,S1_1,S2_1,speed_kmh"]
    rows += [",".join(repr(float(x)) for x in r) for r in zip(t, S1[:, 0], S2[:, 0], S1[:, 1], S2[:, 1], v)]
    return "\n".join(rows), run / "small.toml"


def test_fuzzed_measured_csv_is_read_or_refused_in_one_line(base_csv, tmp_path_factory):
    """Mutated measured CSVs (a cell made empty, NaN, infinite, negative, text; a column dropped or renamed; rows
    cut; bytes inserted): ``read_signals`` and the request's checks (``check_request``: layout, speed, the speed
    channel, the sample rate, the bridges) accept the file or raise one FlexwheelError of one line that names a
    field; no other exception. Hypothesis, 60 files."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from flexwheel.model.errors import FlexwheelError

    base, geometry = base_csv
    work = tmp_path_factory.mktemp("fuzz")

    @settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(data=st.data(), op=st.sampled_from(["cell", "cell", "column", "rows", "bytes"]))
    def check(data, op):
        path = work / "m.csv"
        path.write_bytes(_mutated_csv(base, data, op))
        req = rec.ReconstructRequest(speed_kmh=200.0, geometry=str(geometry), fmax_hz=1000.0, method="kalman")
        try:
            sig = rec.read_signals(path)
            rec.check_request(req, sig, rec._geometry(req, sig))
        except FlexwheelError as e:
            msg = str(e)
            assert "\n" not in msg and msg and ":" in msg.split()[0] + " ", msg

    check()
