"""Our default wheelset against the paper's quoted Section 4.4 figures; writes results/paper_comparison.md.

Run: python benchmarks/paper_comparison.py   (default mesh; ~2-4 min on the 2-core box)
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from flexwheel.cli.response import DEFAULT_H, compute
from flexwheel.model.geometry import default_geometry
from flexwheel.model.response import frequency_sweep
from flexwheel.model.system import assemble_model, omega_from_speed

GAUGES = {"geometry gauge (0.25, 0.70), inner web face": None, "outer web face (0.25, 0.75)": (0.25, 0.75)}


def pct(a, b):
    return 100.0 * (a - b) / b


def main():
    geo = default_geometry()
    model = assemble_model(geo)
    contact = 0
    rows = []
    for name, pt in GAUGES.items():
        point = geo.gauges[0] if pt is None else np.asarray(pt)
        r = {}
        for v, f in ((150, 20.0), (300, 20.0), (150, 100.0), (150, 1000.0)):
            r[(v, f)] = compute(model, v, 1e5, 2.5e4, f, 16, point, contact, DEFAULT_H, 3.0, 3000)
        oms = [omega_from_speed(v, geo.rolling_radius) for v in (0.0, 300.0)]
        sw = frequency_sweep(model, oms, [30.0, 60.0], point, contact, label_modes=False)
        rows.append((name, r, sw))
    L = ["# Our default wheelset against the paper's quoted figures (Section 4.4)", "",
         f"Default wheelset, default mesh ({model.n} dofs), 16-gauge bridges, contact 0, H = {DEFAULT_H}, undamped; "
         "Qa = 100 kN + 25 kN cos(2 pi f t) over 3 revolutions (3000 samples). 'Qm/Qa' is the small-signal ratio of "
         "`flexwheel sweep` (amplitude of the Qm component at f over Q1; phase 180 = reversal). "
         "Produced by `python benchmarks/paper_comparison.py` on the 2-core box.", "",
         "| case | paper | " + " | ".join(n for n, _, _ in rows) + " |", "|---|---|" + "---|" * len(rows)]

    def line(case, paper, fn):
        L.append(f"| {case} | {paper} | " + " | ".join(fn(r, sw) for _, r, sw in rows) + " |")

    def peak(v, f):
        def fn(r, sw):
            d = r[(v, f)]
            e = d["qm"]["max"] - d["qa"]["max"]
            return f"{e / 1e3:+.2f} kN ({pct(d['qm']['max'], d['qa']['max']):+.1f} %)"
        return fn

    def amp(v, f):
        def fn(r, sw):
            d = r[(v, f)]
            return (f"amplitude {d['qm']['amplitude'] / 1e3:.2f} vs {d['qa']['amplitude'] / 1e3:.2f} kN "
                    f"({pct(d['qm']['amplitude'], d['qa']['amplitude']):+.1f} %); Qm/Qa {d['ratio_small_signal']:.3f}, "
                    f"phase {d['phase_deg']:+.0f} deg")
        return fn

    def ratio(i, j):
        return lambda r, sw: f"Qm/Qa = {abs(sw.ratio[i, j]):.4f} ({100 * (abs(sw.ratio[i, j]) - 1):+.2f} %), phase {np.degrees(np.angle(sw.ratio[i, j])):+.0f} deg"

    line("150 km/h, 20 Hz: max peak", "very similar to Qa", peak(150, 20.0))
    line("300 km/h, 20 Hz: max peak", "-4.03 kN (-3.2 %)", peak(300, 20.0))
    line("300 km/h, 20 Hz: amplitude", "under-estimated", amp(300, 20.0))
    line("300 km/h, 30 Hz", "3.7 % error", ratio(1, 0))
    line("~0 km/h, 60 Hz", "5.53 % error", ratio(0, 1))
    line("150 km/h, 100 Hz", "over-estimate (amplification)", amp(150, 100.0))
    line("150 km/h, 1000 Hz", "strong under-estimate, phase reversed", amp(150, 1000.0))
    L += ["", "Table 2 style (16 gauges), kN:", "",
          "| gauge | case | Qa max | Qa min | Qa mean | Qa ampl. | Qm max | Qm min | Qm mean | Qm ampl. (err %) |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for name, r, _ in rows:
        for (v, f), d in r.items():
            qa, qm = d["qa"], d["qm"]
            L.append(f"| {name} | {v} km/h, {f:g} Hz | {qa['max'] / 1e3:.2f} | {qa['min'] / 1e3:.2f} | {qa['mean'] / 1e3:.2f} | "
                     f"{qa['amplitude'] / 1e3:.2f} | {qm['max'] / 1e3:.2f} | {qm['min'] / 1e3:.2f} | {qm['mean'] / 1e3:.2f} | "
                     f"{qm['amplitude'] / 1e3:.2f} ({pct(qm['amplitude'], qa['amplitude']):+.1f}) |")
    out = Path(__file__).parent / "results" / "paper_comparison.md"
    out.write_text("\n".join(L) + "\n")
    print("\n".join(L))


if __name__ == "__main__":
    main()
