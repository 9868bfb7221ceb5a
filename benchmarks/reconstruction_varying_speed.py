"""Validation of ``flexwheel reconstruct --method kalman`` at a changing speed, on synthetic measurements.

The records come from ``model.varying_speed`` (the bridge channels of the wheelset under a known force at a speed
profile: harmonic 1 reduced on one basis, the operators at the current spin, DOP853; a code path apart from the
estimator's zero-order-hold model on a grid of spins): the default wheelset (coarse mesh 0.05 m, on its primary
suspension, pre-stressed at each spin, consistent mass, the suspension's dampers its only damping), 100 kN a wheel
plus a random force of 10 kN rms a wheel, its spectrum falling as 1 / f from 20 Hz to 2 kHz (as a rough track's
force), 0.5 s at 10 kHz, from the steady vibration at the starting speed. Cases:

- ``constant``: 200 km/h throughout (the reference);
- ``braking``: 200 km/h braking at 1.2 m/s^2 (service braking), 2.2 km/h over the record (1.1 %: more than the
  deconvolution takes);
- ``steep``: 200 -> 160 km/h over the record (22 m/s^2, far beyond any braking: a test of the model following);
- ``steep_300``, ``steep_100``: the same 20 % over the record from 300 and from 100 km/h.

Each record is reconstructed from its HDF5 file with the speed channel (``flexwheel reconstruct``'s path) at 0 and
1 % sensor noise (seed 0); for the changing speeds also with the Kalman model held at the record's mean speed (the
angle still from the channel), which shows what following the speed gains. Errors per one-third-octave band 20 Hz -
2 kHz over the valid samples against the true force (no Qm: the record has no calibrated bridges).

    .venv/bin/python benchmarks/reconstruction_varying_speed.py [--duration 0.5] [--work DIR]

Writes benchmarks/results/reconstruction_varying_speed.md and .json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from machine import measured_on  # benchmarks/machine.py

from flexwheel.model.geometry import resolve_geometry
from flexwheel.model.reconstruction import TransferSettings
from flexwheel.model.speed_profile import SpeedProfile
from flexwheel.model.system import assemble_model
from flexwheel.model.units import KMH
from flexwheel.model.varying_speed import ForceSignal, simulate, write_h5
from flexwheel.scenarios import reconstruct as rec

RESULTS = Path(__file__).parent / "results"
MESH = 0.05
STATIC_N, RMS_N = 100e3, 10e3
# start speed and its change over the record, km/h
CASES = {
    "constant": (200.0, 0.0),
    "braking": (200.0, -1.2 * 0.5 / KMH),
    "steep": (200.0, -40.0),
    "steep_300": (300.0, -60.0),
    "steep_100": (100.0, -20.0),
}


def record(work: Path, name: str, duration: float) -> Path:
    path = work / f"{name}.h5"
    if path.is_file():
        return path
    geo = resolve_geometry(None).with_mesh(size=MESH)
    model = assemble_model(geo)
    v0, dv = CASES[name]
    profile = SpeedProfile(np.array([0.0, duration]), np.array([v0, v0 + dv]) * KMH, geo.rolling_radius)
    force = ForceSignal.random([STATIC_N, STATIC_N], RMS_N, 20.0, 2000.0, duration, seed=4, shape=lambda f: 1.0 / f)
    settings = TransferSettings(mass="consistent", loss_factor=0.0)
    t0 = time.perf_counter()
    rec_ = simulate(model, profile, force, duration, 10000.0, settings, fmax_hz=4000.0, start="steady")
    write_h5(rec_, path)
    print(f"{name}: record in {time.perf_counter() - t0:.1f} s")
    return path


def reconstruct(path: Path, noise: float, hold: bool) -> dict:
    sig = rec.read_signals(path)
    req = rec.ReconstructRequest(
        speed_kmh=None, mesh_size=MESH, method="kalman", noise_rms=noise, seed=0, loss_factor=0.0, follow_speed=not hold
    )
    t0 = time.perf_counter()
    res = rec.reconstruct(sig, req)
    elapsed = time.perf_counter() - t0
    out = res.to_dict()
    out["elapsed_s"] = elapsed
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--work", default="runs/reconstruction_varying_speed")
    ap.add_argument("--table-only", action="store_true", help="rewrite the .md from the .json only")
    a = ap.parse_args()
    if a.table_only:
        rows = json.loads((RESULTS / "reconstruction_varying_speed.json").read_text())
        (RESULTS / "reconstruction_varying_speed.md").write_text(markdown(rows, a.duration))
        return
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in CASES:
        path = record(work, name, a.duration)
        for noise in (0.0, 0.01):
            for hold in (False, True) if name != "constant" else (False,):
                r = reconstruct(path, noise, hold)
                label = f"{name}, noise {100 * noise:g} %" + (", model at the mean speed" if hold else "")
                rows.append({"case": label, **r})
                worst = [c["worst_error_db_20_1000_hz"] for c in r["contacts"]]
                print(f"{label}: worst 20 Hz-1 kHz {worst} dB in {r['elapsed_s']:.0f} s", flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "reconstruction_varying_speed.json").write_text(json.dumps(rows, indent=1))
    (RESULTS / "reconstruction_varying_speed.md").write_text(markdown(rows, a.duration))


def markdown(rows: list[dict], duration: float) -> str:
    lines = [
        "# Contact-force reconstruction at a changing speed (method b)",
        "",
        f"`benchmarks/reconstruction_varying_speed.py`, {measured_on()}; records of {duration:g} s "
        "from `model.varying_speed` (default wheelset, mesh 0.05 m, 100 kN + 10 kN rms (1/f, 20 Hz - 2 kHz) a "
        "wheel); error of the reconstructed force per one-third-octave band against the true force (dB).",
        "",
        "| case | contact | speed, km/h | worst 20 Hz-1 kHz, dB | worst 20 Hz-2 kHz, dB | rms error, kN | "
        "true std, kN | coverage of the +-2 sigma band | spins | time, s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        s = r["settings"]
        for c in r["contacts"]:
            e = [abs(x) for x in c["error_db"] if x is not None]
            lines.append(
                f"| {r['case']} | {c['contact']} | {s['speed_kmh_max']:.1f} -> {s['speed_kmh_min']:.1f} | "
                f"{c['worst_error_db_20_1000_hz']:+.2f} | {max(e):.2f} | {c['force_rms_error_n'] / 1e3:.2f} | "
                f"{c['true_std_n'] / 1e3:.2f} | {c['band_coverage']:.2f} | {s.get('kalman_spins', 1)} | "
                f"{r['elapsed_s']:.0f} |"
            )
    lines += ["", "Per band (contact 0), dB:", ""]
    bands = rows[0]["contacts"][0]["bands_hz"]
    lines.append("| case | " + " | ".join(f"{b:.0f}" for b in bands) + " |")
    lines.append("| --- " * (len(bands) + 1) + "|")
    for r in rows:
        err = r["contacts"][0]["error_db"]
        lines.append(f"| {r['case']} | " + " | ".join("-" if x is None else f"{x:+.1f}" for x in err) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
