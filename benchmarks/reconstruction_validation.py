"""Validation of ``flexwheel reconstruct`` (frequency-domain deconvolution) on synthetic measurements.

For each speed (100, 200, 300 km/h) a coupled run over ISO 3095 rail roughness (``flexwheel simulate``: the small
test wheelset of tests/scenarios/test_track_run.py on its primary suspension, pre-stressed, Rayleigh damping
alpha = 10 1/s, beta = 2e-6 s, the default ballasted track, Hertz contact, 100 kN a wheel, H = 2, Warp CPU) gives
the bridge signals and the true contact force. White noise of 0, 0.1 and 1 % of each channel's rms is added (seed 0)
and the forces are reconstructed, then compared per one-third-octave band 20 Hz - 2 kHz over the valid samples with the
true force, as is the statically calibrated Qm. Model-error cases at 200 km/h: consistent mass (the run's is
lumped), damping x 0.5 and x 1.5, speed + 1 %, another mesh (element size 0.07 m against the run's 0.08 m); and
the joint input-state estimator (``--method kalman``) at 1 % noise at each speed. For the 1 % cases the added
noise's expected band level after the inversion (``expected_noise``, from the noise added, not from the residual)
is set against the true force's per band.

    .venv/bin/python benchmarks/reconstruction_validation.py [--duration 0.5] [--work DIR] [--png FIG]

Writes benchmarks/results/reconstruction_validation.md and .json (and the figure with --png). The runs take about
2.5 minutes each on two cores; they are kept in --work and reused.

With ``--wheelset default`` the runs are the embedded default scenario's (the shipped default wheelset, coarse mesh
0.05 m, H = 8, its damping (the suspension's only), track, contact, roughness and output rate) at each speed for
--duration (0.5 s for the results file), stepped by the reduced-order path (``flexwheel simulate --reduced 6000``),
reconstructed at 0 and 1 % noise (and ``--method kalman`` at 1 % with --kalman); they write the section "Default
wheelset" of the results file and reconstruction_validation_default.json, keeping the rest of the file. At
200 km/h, 1 % noise, on the same run, the model used to reconstruct differs from the run's: another mesh (0.04 and
0.06 m against the run's 0.05 m), the primary suspension's dampers x 0.5 and x 1.5 (the run's only damping; the
request's damping_scale scales Rayleigh damping, which this run has none of), speed + 1 %, each by both methods
with --kalman, and by the deconvolution a loss factor of 1e-3 on the rotating body (the default for a measurement)
where the run has none. A second run at 200 km/h has the rail roughness of ISO 3095 over 16 mm - 1.6 m joined to
the ORE B176 low-disturbance track irregularity spectrum over 2 - 5 m (``COMBINED_SPECTRUM``), reconstructed at 0
and 1 % noise (and by method (b) at 1 % with --kalman). About 4.5 minutes in all on two cores with --kalman (four
runs of about 20 s, method (b) about 16 s a case).

    .venv/bin/python benchmarks/reconstruction_validation.py --wheelset default --duration 0.5 [--kalman]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SPEEDS = (100.0, 200.0, 300.0)
ALPHA, BETA = 10.0, 2e-6


def small_geometry() -> str:
    src = (HERE.parent / "tests" / "scenarios" / "test_track_run.py").read_text()
    ns: dict = {}
    exec(src[src.index("WHEEL = ") : src.index("P = 1.0e5")], ns)  # the WHEEL polygon and the SMALL geometry text
    return ns["SMALL"]


def scenario_text(geometry: Path, speed: float, duration: float) -> str:
    return f"""name = "reconstruction_{speed:g}"
[model]
geometry = "{geometry}"
harmonics = 2
[motion]
speed_kmh = {speed}
duration_s = {duration}
[integration]
damping = {{ type = "rayleigh", alpha = {ALPHA}, beta = {BETA} }}
[track]
file = "default"
[contact]
model = "hertz"
static_load_kn = 100.0
[roughness]
kind = "spectrum"
spectrum = "iso3095"
seed = 1
wavelength_m = [0.016, 1.6]
[outputs]
sample_rate_hz = 10000.0
rerun = false
rail_window_m = 0.0
[run]
backend = "warp"
device = "cpu"
"""


def run_once(work: Path, speed: float, duration: float) -> Path:
    from flexwheel.scenarios.run import run_scenario
    from flexwheel.scenarios.schema import load_scenario

    out = work / f"run_{speed:g}"
    res = out / "results.h5"
    if res.is_file():
        return res
    geo = work / "small.toml"
    geo.write_text(small_geometry())
    sc = work / f"run_{speed:g}.toml"
    sc.write_text(scenario_text(geo, speed, duration))
    t0 = time.time()
    run_scenario(load_scenario(sc), out_dir=out, progress=False)
    print(f"  run at {speed:g} km/h: {time.time() - t0:.0f} s")
    return res


REDUCED_FMAX_HZ = 6000.0
DEFAULT_SECTION = "## Default wheelset"


def run_default(work: Path, speed: float, duration: float, roughness: dict | None = None, tag: str = "") -> Path:
    """The embedded default scenario at ``speed`` for ``duration``, on the reduced-order path (its [roughness]
    replaced by ``roughness`` where given; ``tag`` names such a run's folder)."""
    import tomllib

    from flexwheel.scenarios.run import run_scenario
    from flexwheel.scenarios.schema import default_scenario_text, scenario_from_dict, with_reduction

    out = work / f"default_{speed:g}{tag}"
    res = out / "results.h5"
    if res.is_file():
        return res
    d = tomllib.loads(default_scenario_text())
    d["name"] = f"reconstruction_default_{speed:g}{tag}"
    d["motion"] = {"speed_kmh": speed, "duration_s": duration}
    d["outputs"]["rail_window_m"] = 0.0
    if roughness is not None:
        d["roughness"] = roughness
    sc = with_reduction(scenario_from_dict(d, name=d["name"], source="<embedded default>"), REDUCED_FMAX_HZ)
    t0 = time.time()
    run_scenario(sc, out_dir=out, progress=False)
    print(f"  default wheelset at {speed:g} km/h: {time.time() - t0:.0f} s")
    return res


# The rail roughness of the irregularity case: (spectrum, shortest and longest band centre, m). ISO 3095 up to the
# runs' 1.6 m, the ORE B176 low-disturbance spectrum (``model.roughness.german``) from the next band, 2 m, to 5 m.
COMBINED_SPECTRUM = (("iso3095", 0.016, 1.6), ("german:low", 2.0, 5.0))


def combined_levels() -> list[tuple[float, float, str]]:
    """(band centre m, level dB re 1 um, spectrum) of ``COMBINED_SPECTRUM``, longest wavelength first."""
    from flexwheel.model.roughness import band_centres, spectrum

    rows = []
    for name, lmin, lmax in COMBINED_SPECTRUM:
        c = band_centres(lmin, lmax)
        rows += [(float(w), float(lv), name) for w, lv in zip(c, spectrum(name).band_levels_db(c))]
    return sorted(rows, reverse=True)


def combined_roughness(work: Path) -> dict:
    """The [roughness] table of the irregularity run: the combined levels as a CSV (wavelength_m, level_db) in
    ``work``, the default scenario's seed, the band 16 mm - 5 m."""
    path = work / "iso3095_ore_b176_low.csv"
    rows = combined_levels()
    path.write_text("wavelength_m,level_db\n" + "".join(f"{w:.10g},{lv:.6f}\n" for w, lv, _ in rows))
    return {"kind": "spectrum", "spectrum": str(path), "seed": 1, "wavelength_m": [rows[-1][0], rows[0][0]]}


def case(results: Path, speed: float, label: str, suspension_damping: float | None = None, **kw) -> tuple:
    from flexwheel.scenarios.reconstruct import ReconstructRequest, read_signals, reconstruct

    req = dict(speed_kmh=speed, noise_rms=0.01, seed=0, mass="lumped")
    req.update(kw)
    t0 = time.time()
    extra = {}
    if suspension_damping is not None:  # the primary suspension's dampers times this in the model (the run's kept)
        from flexwheel.model.suspension import PrimarySuspension

        req["damper_scale"] = suspension_damping
        base = PrimarySuspension().vertical_damping
        extra = {"suspension_damping_scale": suspension_damping, "vertical_damping_n_s_m": suspension_damping * base}
    r = reconstruct(read_signals(results), ReconstructRequest(**req))
    row = {"label": label, "request": req, **extra, "wall_s": time.time() - t0, **r.to_dict()}
    row["run_speed_kmh"] = speed  # the run's (the result's speed_kmh is the model's)
    return row, r


def expected_noise(results: Path, row: dict) -> list[list[float | None]]:
    """Per contact and band, the expected level (dB re 1 N, as ``true_db``) of the sensor noise added to the run
    (noise_rms times each clean channel's rms, white to the Nyquist frequency) after the inversion at the lambda
    used: each DFT line of the demodulated signal of bridge b carries noise of variance N (s1_b^2 + s2_b^2) on both
    mirrors; through the line's Tikhonov estimator R_k (static line unregularised) a force line gets
    sum_a |R_k,ca|^2 v_a; the band power of that stationary noise over the Hann-windowed valid samples follows
    (``reconstruction_bands.noise_power``). Independent of the residual-based estimate behind noise_db (which holds
    model error too)."""
    import numpy as np

    from flexwheel.model.reconstruction import BridgeTransfer
    from flexwheel.model.reconstruction_bands import noise_power
    from flexwheel.model.system import assemble_model
    from flexwheel.scenarios.reconstruct import (
        ReconstructRequest,
        _geometry,
        check_request,
        read_signals,
        settings_for,
    )

    rq = row["request"]
    sig = read_signals(results)
    req = ReconstructRequest(**rq)
    geo = _geometry(req, sig)
    omega, points, layout, _, _ = check_request(req, sig, geo)
    tr = BridgeTransfer.build(assemble_model(geo), omega, points, layout, req.fmax_hz, settings_for(req, sig))
    N, fs = len(sig.t), sig.fs
    var_ch = (rq["noise_rms"] ** 2) * (np.mean(sig.S1**2, axis=0) + np.mean(sig.S2**2, axis=0))  # (nb,) complex d
    k = np.flatnonzero(np.arange(N // 2 + 1) * fs / N <= req.fmax_hz * (1 + 1e-12))
    nu = 2 * np.pi * k * fs / N
    A = np.concatenate([tr(nu), np.conj(tr(-nu))], axis=1)
    U, s, Vh = np.linalg.svd(A, full_matrices=False)
    lam = np.where(k == 0, 0.0, row["settings"]["lambda_rel"] * s.max())[:, None]
    R = np.einsum("kij,ki,kai->kja", np.conj(Vh), s / (s * s + lam**2), np.conj(U))  # (K, nc, 2 nb)
    var = N * np.einsum("kca,a->kc", np.abs(R) ** 2, np.concatenate([var_ch, var_ch]))  # E|Q^_k|^2
    t = sig.t - sig.t[0]
    n = int(np.sum((t >= row["valid_from_s"] - 1e-9) & (t <= row["valid_to_s"] + 1e-9)))
    out = []
    for c, b in enumerate(row["contacts"]):
        centres = np.asarray(b["bands_hz"])
        Pn = noise_power(n, fs, centres, k * fs / N, var[:, c] / N)
        lvl = 10 * np.log10(2 * Pn / (n * n * 0.375))
        out.append([float(v) if e is not None else None for v, e in zip(lvl, b["error_db"])])
    return out


def noise_table(rows: list[dict]) -> list[str]:
    """Per 1 % noise case (contact 0): the true force's band level, the added noise's expected level after the
    inversion, their difference and the error, dB."""
    lines = [
        "",
        "Expected noise against the force, 1 % noise, contact 0 (`expected_noise`: the added noise through the "
        "estimator at the lambda used): true force level / expected noise level (dB re 1 N) / noise - true / error "
        "(dB)",
        "",
    ]
    picked = [r for r in rows if "expected_noise_db" in r]
    first = picked[0]["contacts"][0]["bands_hz"]
    lines.append("| case | " + " | ".join(f"{f:.0f}" for f in first) + " |")
    lines.append("| --- |" + " --- |" * len(first))
    for row in picked:
        b = row["contacts"][0]
        cells = []
        for tr, nz, e in zip(b["true_db"], row["expected_noise_db"][0], b["error_db"]):
            if tr is None or nz is None or e is None:
                cells.append("-")
            else:
                cells.append(f"{tr:.0f} / {nz:.0f} / {nz - tr:+.0f} / {e:+.1f}")
        lines.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    return lines


def band_table(rows: list[dict]) -> list[str]:
    """Per case, contact 0: the reconstruction's and Qm's band errors and noise_db."""
    lines = ["", "Per band (contact 0): error of the reconstruction / of Qm / noise_db, dB", ""]
    first = rows[0]["contacts"][0]["bands_hz"]
    lines.append("| case | " + " | ".join(f"{f:.0f}" for f in first) + " |")
    lines.append("| --- |" + " --- |" * len(first))
    for row in rows:
        b = row["contacts"][0]
        nz = b.get("noise_db", [None] * len(b["bands_hz"]))
        cells = [f"{_f(e, 1)} / {_f(q, 1)} / {_f(n, 0)}" for e, q, n in zip(b["error_db"], b["qm_error_db"], nz)]
        lines.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    return lines


def markdown(rows: list[dict], duration: float) -> str:
    lines = [
        "# Contact-force reconstruction: validation (frequency-domain deconvolution)",
        "",
        f"`benchmarks/reconstruction_validation.py`, {time.strftime('%Y-%m-%d')}, coupled runs of {duration:g} s over "
        "ISO 3095 roughness (wavelengths 16 mm - 1.6 m) on the small test wheelset (H = 2, Rayleigh alpha = 10 1/s, "
        "beta = 2e-6 s), white sensor noise on every channel (0, 0.1, 1 % of its rms; the model-error cases at 1 %), "
        "one-third-octave level error against the true force over the valid samples (dB; '-' a band with fewer than "
        "2 lines). noise_db: the propagated noise's expected level against the true force's in the band.",
        "",
        "| case | contact | worst 20 Hz-1 kHz, dB | the same, bands with noise_db <= -10 | Qm worst, dB | "
        "worst 20 Hz-2 kHz, dB | rms error, kN | Qm rms error, kN | true std, kN | band +-, kN | coverage |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        for b in row["contacts"]:
            w2 = max((abs(e) for e in b["error_db"] if e is not None), default=None)
            clear = [
                abs(e)
                for e, n, f in zip(b["error_db"], b.get("noise_db", [None] * len(b["bands_hz"])), b["bands_hz"])
                if e is not None and (n is None or n <= -10.0) and 19.9 <= f <= 1001
            ]
            lines.append(
                f"| {row['label']} | {b['contact']} | {_f(b['worst_error_db_20_1000_hz'])} | "
                f"{_f(max(clear) if clear else None)} ({len(clear)} bands) | "
                f"{_f(b.get('worst_qm_error_db_20_1000_hz'))} | {_f(w2)} | {b['force_rms_error_n'] / 1e3:.2f} | "
                f"{b.get('qm_rms_error_n', float('nan')) / 1e3:.2f} | {b['true_std_n'] / 1e3:.2f} | "
                f"{row['band_halfwidth_n'][b['contact']] / 1e3:.2f} | {b['band_coverage']:.2f} |"
            )
    lines += band_table(rows)
    if any("expected_noise_db" in r for r in rows):
        lines += noise_table(rows)
    return "\n".join(lines) + "\n"


def clear_bands(row: dict) -> list[list[bool]]:
    """Per contact and band: the added noise's expected level after the inversion (``expected_noise``) is at least
    10 dB below the true force's."""
    return [
        [tr is not None and nz is not None and nz - tr <= -10.0 for tr, nz in zip(b["true_db"], noise)]
        for b, noise in zip(row["contacts"], row["expected_noise_db"])
    ]


def _worst(values, keep) -> tuple[float | None, int]:
    picked = [abs(v) for v, k in zip(values, keep) if v is not None and k]
    return (max(picked) if picked else None), len(picked)


def default_markdown(rows: list[dict], duration: float) -> str:
    """The results file's section for the default wheelset: per speed and case, the worst band error of the
    reconstruction and of Qm over 20 Hz - 1 kHz, and over the bands clear of the noise (those where the 1 % case's
    expected noise is >= 10 dB below the force, the same bands for every case of the speed)."""
    lines = [
        DEFAULT_SECTION,
        "",
        f"`benchmarks/reconstruction_validation.py --wheelset default --duration {duration:g}`, "
        f"{time.strftime('%Y-%m-%d')}: the embedded default scenario (the default wheelset, coarse mesh 0.05 m, "
        "H = 8, the default ballasted track, Hertz contact, 100 kN a wheel, ISO 3095 roughness 16 mm - 1.6 m, "
        f"20 kHz output) at each speed for {duration:g} s, stepped by the reduced-order path "
        f"(`flexwheel simulate --reduced {REDUCED_FMAX_HZ:g}`), reconstructed with the run's model (lumped mass); "
        f"{machine()}. Model-error cases: the 200 km/h run at 1 % noise reconstructed with another mesh, the "
        "primary suspension's dampers (the run's only damping) x 0.5 and x 1.5, the speed + 1 %, a loss factor "
        "of 1e-3 (the run has none). Irregularity cases: a second 200 km/h run whose rail roughness is ISO 3095 "
        "over 16 mm - 1.6 m joined to the ORE B176 low-disturbance spectrum over 2 - 5 m (table below). "
        "Worst one-third-octave level error against the true force over the valid samples, contact 0 / 1, dB; "
        "'clear': the bands 20 Hz - 1 kHz where the 1 % noise's expected level after the inversion "
        "(`expected_noise`) is 10 dB or more below the true force's (their count; for the model-error cases "
        "those of the run's own 1 % case).",
        "",
        "| case | worst 20 Hz-1 kHz | Qm worst 20 Hz-1 kHz | worst, clear bands | Qm worst, clear bands | "
        "rms error, kN | Qm rms error, kN | true std, kN | coverage | wall, s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        cells = {"w": [], "q": [], "wc": [], "qc": []}
        for b, keep in zip(row["contacts"], row["clear"]):
            band = [19.9 <= f <= 1001 for f in b["bands_hz"]]
            cells["w"].append(_f(b["worst_error_db_20_1000_hz"]))
            cells["q"].append(_f(b.get("worst_qm_error_db_20_1000_hz")))
            both = [k and i for k, i in zip(keep, band)]
            w, n = _worst(b["error_db"], both)
            cells["wc"].append(f"{_f(w)} ({n})")
            cells["qc"].append(f"{_f(_worst(b['qm_error_db'], both)[0])} ({n})")
        c = row["contacts"]

        def per(key, scale=1e-3, c=c):
            return " / ".join(f"{b.get(key, float('nan')) * scale:.2f}" for b in c)

        lines.append(
            f"| {row['label']} | {' / '.join(cells['w'])} | {' / '.join(cells['q'])} | {' / '.join(cells['wc'])} | "
            f"{' / '.join(cells['qc'])} | {per('force_rms_error_n')} | {per('qm_rms_error_n')} | "
            f"{per('true_std_n')} | {per('band_coverage', 1.0)} | {row['wall_s']:.1f} |"
        )
    lines += band_table(rows)
    lines += noise_table([r for r in rows if "expected_noise_db" in r])
    irr = [r for r in rows if r.get("group") == "irregularity"]
    if irr:
        lines += spectrum_table(IRREGULARITY_SPEED)
        base = [r for r in rows if r.get("group") == "noise" and r["run_speed_kmh"] == IRREGULARITY_SPEED]
        lines += irregularity_table(base, irr)
    return "\n".join(lines) + "\n"


def spectrum_table(speed_kmh: float) -> list[str]:
    """The irregularity run's rail roughness per band: centre wavelength, level, spectrum, frequency at the speed."""
    lines = [
        "",
        f"Rail roughness of the irregularity run (both rails, seed 1): band centre wavelength, level (dB re 1 um), "
        f"the spectrum it is taken from, its frequency at {speed_kmh:g} km/h",
        "",
        "| wavelength, m | level, dB | spectrum | Hz |",
        "| --- | --- | --- | --- |",
    ]
    rows = combined_levels()
    for w, lv, name in rows:
        if w >= 0.5:
            lines.append(f"| {w:.3g} | {lv:.1f} | {name} | {speed_kmh / 3.6 / w:.1f} |")
    lines.append(f"| {rows[-1][0]:.3g} - 0.4 | ISO 3095 | iso3095 | above {speed_kmh / 3.6 / 0.4:.0f} |")
    return lines


def _pair(row: dict | None, value, nd: int, signed: bool = True) -> str:
    """Contact 0 / 1 of ``value(contact, k)`` formatted as ``_f`` (unsigned: without the +); '-' without the row."""
    if row is None:
        return "-"
    cells = [_f(value(c, k), nd) for k, c in enumerate(row["contacts"])]
    return " / ".join(cells if signed else [c.lstrip("+") for c in cells])


def _noise_over_true(row: dict, i: int):
    def value(c, k):
        nz, tr = row["expected_noise_db"][k][i], c["true_db"][i]
        return None if nz is None or tr is None else nz - tr

    return value


def irregularity_table(base: list[dict], irr: list[dict]) -> list[str]:
    """Per band 20 Hz - 1 kHz, contact 0 / 1: the true force's level and the errors of the 1 % cases (both methods)
    and of Qm, on the ISO 3095 run and on the irregularity run, and the expected noise against the force."""

    def pick(rows, label_end):
        return next((r for r in rows if r["label"].endswith(label_end)), None)

    cols = [("ISO 3095", base), ("+ ORE B176", irr)]
    keys = ("true", "noise - true", "error", "error (b)", "Qm")
    lines = [
        "",
        "Per band, without and with the irregularity, 200 km/h, contact 0 / 1 (dB): true force level (re 1 N); "
        "expected noise - true (1 %); error at 1 % noise, deconvolution; the same, method (b); Qm's error",
        "",
        "| band, Hz | " + " | ".join(f"{h}: {k}" for h, _ in cols for k in keys) + " |",
        "| --- |" + " --- |" * (len(keys) * len(cols)),
    ]
    for i, f in enumerate(base[0]["contacts"][0]["bands_hz"]):
        if not 19.9 <= f <= 1001:
            continue
        cells = []
        for _, rows in cols:
            one, kal = pick(rows, "noise 1 %"), pick(rows, "noise 1 %, kalman")
            cells += [
                _pair(one, lambda c, k, i=i: c["true_db"][i], 0, signed=False),
                _pair(one, _noise_over_true(one, i), 0),
                _pair(one, lambda c, k, i=i: c["error_db"][i], 1),
                _pair(kal, lambda c, k, i=i: c["error_db"][i], 1),
                _pair(one, lambda c, k, i=i: c["qm_error_db"][i], 1),
            ]
        lines.append(f"| {f:.0f} | " + " | ".join(cells) + " |")
    return lines


def write_results(text: str | None = None, section: str | None = None) -> None:
    """Write the results file: ``text`` replaces the small wheelset's part, ``section`` the default wheelset's
    (each kept from the file when not given)."""
    path = HERE / "results" / "reconstruction_validation.md"
    old = path.read_text() if path.is_file() else ""
    head, _, tail = old.partition(DEFAULT_SECTION)
    text = head.rstrip() + "\n" if text is None else text
    section = (DEFAULT_SECTION + tail).rstrip() + "\n" if section is None and tail else section
    out = text if section is None else text.rstrip() + "\n\n" + section
    path.write_text(re.sub(r"\n{3,}", "\n\n", out))


DEFAULT_MODEL_ERRORS = (
    ("mesh 0.04 m", {"mesh_size": 0.04}),
    ("mesh 0.06 m", {"mesh_size": 0.06}),
    ("suspension dampers x 0.5", {"suspension_damping": 0.5}),
    ("suspension dampers x 1.5", {"suspension_damping": 1.5}),
    ("speed + 1 %", {"speed_kmh": 202.0}),
    ("loss factor 1e-3", {"loss_factor": 1e-3}),
)
IRREGULARITY_SPEED = 200.0
IRREGULARITY_TAG = "_irregularity"


def noise_cases(res: Path, v: float, kalman: bool, prefix: str, group: str) -> list[dict]:
    """The run at 0 and 1 % noise (and by method (b) at 1 %), the clear bands those of its 1 % case."""
    mine = []
    for noise in (0.0, 0.01):
        row, r = case(res, v, f"{prefix}, noise {100 * noise:g} %", noise_rms=noise)
        print(r.table().splitlines()[0], f"({row['wall_s']:.1f} s)")
        mine.append(row)
    mine[1]["expected_noise_db"] = expected_noise(res, mine[1])
    if kalman:
        row, r = case(res, v, f"{prefix}, noise 1 %, kalman", noise_rms=0.01, method="kalman")
        print(r.table().splitlines()[0], f"({row['wall_s']:.1f} s)")
        mine.append(row)
    for row in mine:
        row["group"] = group
        row["clear"] = clear_bands(mine[1])
    return mine


def model_error_cases(res: Path, v: float, kalman: bool, clear: list) -> list[dict]:
    """1 % noise on the run at ``v``, reconstructed with a model unlike the run's (``DEFAULT_MODEL_ERRORS``)."""
    rows = []
    for name, kw in DEFAULT_MODEL_ERRORS:
        # method (b)'s time-domain model takes no loss factor (it refuses one)
        for method in ("deconvolution", "kalman") if kalman and "loss_factor" not in kw else ("deconvolution",):
            label = f"{v:g} km/h, 1 %, {name}" + (", kalman" if method == "kalman" else "")
            row, r = case(res, v, label, noise_rms=0.01, method=method, **kw)
            print(r.table().splitlines()[0], f"({row['wall_s']:.1f} s)")
            row["group"], row["clear"] = "model error", clear
            rows.append(row)
    return rows


def machine() -> str:
    from machine import cpu_model  # benchmarks/machine.py

    return f"{os.cpu_count()}-core {cpu_model()}"


def main_default(a) -> None:
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    speeds = [float(s) for s in a.speeds.split(",")]
    for v in speeds:
        res = run_default(work, v, a.duration)
        mine = noise_cases(res, v, a.kalman, f"{v:g} km/h", "noise")
        rows += mine
        if v == IRREGULARITY_SPEED:
            rows += model_error_cases(res, v, a.kalman, mine[1]["clear"])
    if IRREGULARITY_SPEED in speeds:
        v = IRREGULARITY_SPEED
        t0 = time.time()
        res = run_default(work, v, a.duration, combined_roughness(work), IRREGULARITY_TAG)
        print(f"  irregularity run ready: {time.time() - t0:.0f} s")
        rows += noise_cases(res, v, a.kalman, f"{v:g} km/h, ISO 3095 + ORE B176", "irregularity")
    (HERE / "results" / "reconstruction_validation_default.json").write_text(json.dumps(rows, indent=1))
    section = default_markdown(rows, a.duration)
    write_results(section=section)
    print(section)


def _f(v, nd=2) -> str:
    return "-" if v is None else f"{v:+.{nd}f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--work", default="/tmp/flexwheel_reconstruction_runs")
    ap.add_argument("--png", default=None)
    ap.add_argument("--speeds", default=",".join(f"{s:g}" for s in SPEEDS))
    ap.add_argument("--wheelset", choices=("small", "default"), default="small")
    ap.add_argument("--kalman", action="store_true", help="with --wheelset default: also --method kalman at 1 %%")
    a = ap.parse_args()
    if a.wheelset == "default":
        main_default(a)
        return
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    rows, figs = [], {}
    speeds = [float(s) for s in a.speeds.split(",")]
    for v in speeds:
        res = run_once(work, v, a.duration)
        for noise in (0.0, 0.001, 0.01):
            row, r = case(res, v, f"{v:g} km/h, noise {100 * noise:g} %", noise_rms=noise)
            rows.append(row)
            print(r.table().splitlines()[0])
            if noise == 0.01:
                figs[v] = r
                row["expected_noise_db"] = expected_noise(res, row)
        row, _ = case(res, v, f"{v:g} km/h, noise 1 %, kalman", noise_rms=0.01, method="kalman")
        rows.append(row)
        if v == 200.0:
            for label, kw in (
                ("200 km/h, consistent mass", {"mass": "consistent"}),
                ("200 km/h, damping x 0.5", {"damping_scale": 0.5}),
                ("200 km/h, damping x 1.5", {"damping_scale": 1.5}),
                ("200 km/h, speed + 1 %", {"speed_kmh": 202.0}),
                ("200 km/h, mesh 0.07 m", {"mesh_size": 0.07}),
            ):
                row, _ = case(res, v, label, **kw)
                rows.append(row)
    out = HERE / "results"
    (out / "reconstruction_validation.json").write_text(json.dumps(rows, indent=1))
    text = markdown(rows, a.duration)
    write_results(text=text)
    print(text)
    if a.png and 200.0 in figs:
        figs[200.0].plot(a.png)


if __name__ == "__main__":
    main()
