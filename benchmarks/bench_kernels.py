"""Speed of the explicit step: steps/s and achieved bytes/s for the default wheelset at H = 8, 16, 32.

    python benchmarks/bench_kernels.py prepare --out .bench/default.npz      # here: mesh (gmsh) + dt_critical
    python benchmarks/bench_kernels.py run --mesh .bench/default.npz --device cuda --backends warp,taichi,numpy

``prepare`` meshes the default geometry and saves the mesh and the critical time step of every harmonic
(power iteration, Lagrangian frame at 300 km/h); ``run`` assembles the model from the saved mesh without
gmsh and times each backend, the NumPy/SciPy reference on the same machine in the same call, and the card's
device-to-device copy bandwidth (wp.copy of a large array, bytes read + written). Bytes of a step
(``StepTables.bytes_per_step``): the structural non-zeros of A, C, S once as 3x3 node blocks (12 float64 and an
int32 column a block, block pointers), the state
(u_{n+1/2}, v) read and written once (4 x 3N x (H+1) x 2 float64), node masses, class and load indices.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

OMEGA = 195.39  # 300 km/h on the default wheelset


def prepare(out: str, H: int) -> None:
    from flexwheel.kernels import make_integrator
    from flexwheel.model.geometry import default_geometry
    from flexwheel.model.system import assemble_model

    model = assemble_model(default_geometry())
    it = make_integrator(model.lumped(), OMEGA, H, backend="numpy")
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, nodes=model.mesh.nodes, elements=model.mesh.elements, order=model.mesh.order,
             dtc_h=np.array(list(it.dt_critical)), dtc=np.array(list(it.dt_critical.values())))
    print(json.dumps({f"h={h}": dt for h, dt in it.dt_critical.items()}, indent=0))


def load_model(path: str):
    from flexwheel.model.geometry import default_geometry
    from flexwheel.model.mesh import Mesh
    from flexwheel.model.system import assemble_model

    d = np.load(path)
    mesh = Mesh(d["nodes"], d["elements"], int(d["order"]))
    dtc = dict(zip((int(h) for h in d["dtc_h"]), (float(x) for x in d["dtc"])))
    return assemble_model(default_geometry(), mesh).lumped(), dtc


def copy_bandwidth(device: str, reps: int = 20) -> float:
    """Bytes (read + written) per second of wp.copy between two device arrays, median of reps."""
    import warp as wp

    wp.init()
    n = (2 << 30 if device.startswith("cuda") else 256 << 20) // 8
    a = wp.array(np.random.default_rng(0).standard_normal(1 << 20).repeat(n >> 20), dtype=wp.float64, device=device)
    b = wp.zeros(n, dtype=wp.float64, device=device)
    wp.copy(b, a)
    wp.synchronize_device(device)
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        wp.copy(b, a)
        wp.synchronize_device(device)
        times.append(time.perf_counter() - t)
    return 2 * n * 8 / float(np.median(times))


def sync(backend: str, device: str) -> None:
    if backend == "warp":
        import warp as wp

        wp.synchronize_device("cuda:0" if device == "cuda" else "cpu")
    elif backend == "taichi":
        import taichi as ti

        ti.sync()


def time_backend(model, dtc, H, backend, device, min_time=2.0):
    """(steps/s, integrator) after a warm-up block (compilation and graph capture kept out)."""
    from flexwheel.kernels import make_integrator

    dt = 0.9 * min(dtc[h] for h in range(H + 1))
    it = make_integrator(model, OMEGA, H, backend=backend, device=device, dt=dt, dt_critical=dtc)
    rng = np.random.default_rng(1)
    it.set_state(rng.standard_normal((H + 1, 2, model.n)) * 1e-6, rng.standard_normal((H + 1, 2, model.n)) * 1e-3)
    block = 256 if backend != "numpy" else 4
    it.step(block, np.full((block, 2, 2), 1e5))
    sync(backend, device)
    n, el = 0, 0.0
    t0 = time.perf_counter()
    while el < min_time:
        it.step(block, np.full((block, 2, 2), 1e5))
        n += block
        sync(backend, device)
        el = time.perf_counter() - t0
    return n / el, it


def agreement(model, dtc, H, backend, device, n=256):
    """Max relative difference of (U, V) and of the energies from the numpy reference after n steps (same start,
    same loads); the backend takes them in blocks of 1, n/2 - 1 and n/2 steps (graphs of odd and even length)."""
    from flexwheel.kernels import make_integrator

    dt = 0.9 * min(dtc[h] for h in range(H + 1))
    rng = np.random.default_rng(2)
    U = rng.standard_normal((H + 1, 2, model.n)) * 1e-6
    V = rng.standard_normal((H + 1, 2, model.n)) * 1e-3
    F = rng.uniform(0, 1, (n, 2, 2)) * 1e5
    out = []
    for be, dev, blocks in (("numpy", "cpu", (n,)), (backend, device, (1, n // 2 - 1, n - n // 2))):
        it = make_integrator(model, OMEGA, H, backend=be, device=dev, dt=dt, dt_critical=dtc)
        it.set_state(U, V, t=0.0)
        done = 0
        for m in blocks:
            it.step(m, F[done:done + m])
            done += m
        out.append((*it.state(), it.energy()))
    (u0, v0, e0), (u1, v1, e1) = out
    return max([float(np.abs(a - b).max() / np.abs(a).max()) for a, b in ((u0, u1), (v0, v1))]
               + [abs(e1[k] - e0[k]) / abs(e0[k]) for k in e0])


_PRODUCT: dict = {}


# Patches of kernels/warp_backend.py's source timed as variants of its flow schedule (``patched_backend``):
# "cg": the state read through L2 only (__ldcg) and no fence after a neighbour's counter is seen; "sleep": a
# neighbour's counter polled every 32 ns (__nanosleep) instead of back to back; "acqrel": the waits and the publish
# fenced with fence.acq_rel.gpu instead of __threadfence (fence.sc); "notile": the node blocks read from global
# memory at every step, as before the tile (the eighth session's flow kernel); "tile192": a tile of 192 node blocks
# instead of 320 (less shared memory a thread block, more L1; 128 threads a block only, on the default wheelset);
# "r168": the flow kernel held to 168 registers a thread instead of 128 (12 warps an SM at 128 threads, not 16).
# Measured and dropped since (ninth session, kernels_h100.md): "lean96", the flow kernel at 96 registers a thread.
NOTILE = [(f"                tile_step(i, f - nh * i, s, nh, b0, bptr, {x},",
           f"                node_step(i, f - nh * i, s, nh, bptr, bcol, bval, {x},")
          for x in ("uh_a, v_a, uh_b, v_b", "uh_b, v_b, uh_a, v_a")] + [
    ("    stage_tile(lane, tb, b0, int(ldi(bptr, (hi - 1) / nh + 1)) - b0, bcol, bval)\n", "")]
PATCHES = {
    "cg": [("}\n__threadfence();\n#endif", "}\n#endif"),
           ('@wp.func_native("return x.data[o];")',
            '@wp.func_native("""\n#if defined(__CUDA_ARCH__)\nreturn __ldcg(x.data + o);\n#else\nreturn x.data[o];\n'
            '#endif\n""")')],
    "sleep": [("while (*p < s) {", "while (*p < s) {\n    __nanosleep(32);")],
    "acqrel": [("}\n__threadfence();\n#endif", "}\nasm volatile(\"fence.acq_rel.gpu;\" ::: \"memory\");\n#endif"),
               ("    __threadfence();\n    *((volatile int*)progress.data + g) = s;",
                "    asm volatile(\"fence.acq_rel.gpu;\" ::: \"memory\");\n    *((volatile int*)progress.data + g) = s;")],
    "notile": NOTILE,
    "tile192": [("TILE = 320", "TILE = 192")],
    "r168": [("@wp.kernel(grid_stride=False, cuda_max_registers=128)\ndef flow_kernel(",
              "@wp.kernel(grid_stride=False, cuda_max_registers=168)\ndef flow_kernel(")],
}


def patch_list(name: str) -> list:
    """The (old, new) source replacements of PATCHES[a] for each a of name = "a+b+..", in order."""
    parts = name.split("+")
    for a in parts:
        if a not in PATCHES:
            raise ValueError(f"warp variant flow-{name}: no patch {a!r} (patches: {', '.join(PATCHES)})")
    return [r for a in parts for r in PATCHES[a]]


def patched_backend(name: str):
    """WarpBackend of a copy of kernels/warp_backend.py with PATCHES[name] applied (name "a+b": PATCHES["a"], then
    PATCHES["b"]), imported from a file of its own (Warp reads its kernels' source) as a module of flexwheel.kernels."""
    import importlib.util
    import tempfile

    import flexwheel.kernels.warp_backend as wb

    src = Path(wb.__file__).read_text()
    for old, new in patch_list(name):
        if old not in src:
            raise ValueError(f"patch {name!r}: {old!r} is not in warp_backend.py")
        src = src.replace(old, new, 1)
    name = name.replace("+", "_")
    path = Path(tempfile.mkdtemp()) / f"warp_backend_{name}.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location(f"flexwheel.kernels.warp_backend_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod.WarpBackend


def use_warp_variant(variant: str, threads: int | None = None) -> None:
    """Point backend 'warp' at the product ("product": schedule and block size tuned on the card, ``WarpBackend``),
    one of its two schedules alone ("graph": a step a launch in CUDA graphs; "flow": a block of steps a launch), or
    the two-kernel candidate ("split", ``warp_split``), at ``threads`` CUDA threads a block (None: tuned). Each is a
    subclass; the product class is never modified."""
    import flexwheel.kernels.warp_backend as wb

    product = _PRODUCT.setdefault("product", wb.WarpBackend)
    if variant in ("graph", "flow"):
        base = type(f"{variant.title()}Backend", (product,), {"schedule": variant})
    elif variant.startswith("flow-"):
        name = "".join(a.title() for a in variant[5:].split("+"))
        base = type(f"Flow{name}Backend", (patched_backend(variant[5:]),), {"schedule": "flow"})
    elif variant == "split":
        sys.path.insert(0, str(Path(__file__).parent))
        from warp_split import SplitBackend

        base = SplitBackend
    else:
        base = product
    wb.WarpBackend = base if threads is None else type(base.__name__, (base,), {"threads": threads})


def use_taichi_launch(launch: str) -> None:
    """'graph': the product's block as one ti.graph run; 'direct': the same block launched UNROLL steps a Python
    call (the path the graph replaced), for a same-run comparison."""
    import flexwheel.kernels.taichi_backend as tb

    product = _PRODUCT.setdefault("taichi", tb.TaichiBackend)
    if launch == "graph":
        tb.TaichiBackend = product
    else:
        def direct(self, n):
            for j in range(0, n * tb.UNROLL, tb.UNROLL):
                self._run(tb.UNROLL, j)

        tb.TaichiBackend = type("DirectTaichiBackend", (product,), {"_run_graph": direct})


def run(mesh: str, device: str, backends: list[str], Hs: list[int], out: str | None, warp_threads: int | None = None,
        warp_variant: str = "product", taichi_launch: str = "graph") -> None:
    from flexwheel.kernels.integrator import BLOCK

    model, dtc = load_model(mesh)
    if "warp" in backends:
        use_warp_variant(warp_variant, warp_threads)
    if "taichi" in backends:
        use_taichi_launch(taichi_launch)
    try:
        bw = copy_bandwidth("cuda:0" if device == "cuda" else "cpu")
    except ImportError:
        bw = float("nan")
    lines = [f"# Explicit step speed, default wheelset ({model.mesh.n_nodes} nodes, {model.n} dofs), 300 km/h", "",
             f"machine: {platform.node()} {platform.processor() or platform.machine()}; device: {device_name(device)}",
             f"device-to-device copy bandwidth (wp.copy, read + write): {bw / 1e9:.0f} GB/s",
             f"Warp step: {warp_variant}, CUDA threads per block: {warp_threads or 'tuned (WarpBackend._tune)'}; "
             "Taichi block launch: "
             f"{taichi_launch}", "",
             "| H | backend | device | steps/s | bytes/step (MB) | achieved GB/s | % of copy | % of copy, node blocks "
             "once a launch (flow) | x SciPy | max rel. diff vs numpy, state and energies (256 steps at H=8, 16 else) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    rows = []
    for H in Hs:
        ref, _ = time_backend(model, dtc, H, "numpy", "cpu", min_time=3.0)
        for be in backends:
            dev = "cpu" if be == "numpy" else device
            sps, it = (ref, None) if be == "numpy" else time_backend(model, dtc, H, be, dev)
            if it is None:
                from flexwheel.kernels import make_integrator

                it = make_integrator(model, OMEGA, H, backend="numpy", dt=0.9 * min(dtc[h] for h in range(H + 1)),
                                     dt_critical=dtc)
            nb = it._tab.bytes_per_step()
            diff = 0.0 if be == "numpy" else agreement(model, dtc, H, be, dev, n=256 if H <= 8 else 16)
            row = dict(H=H, backend=be, device=dev, steps_per_s=sps, bytes_per_step=nb, gbs=sps * nb / 1e9,
                       frac_copy=sps * nb / bw, speedup=sps / ref, diff=diff)
            staged = "-"
            if be == "warp":
                row["threads"] = it._b.block_dim
                row["schedule"] = getattr(it._b, "schedule", None)
                row["tune_us"] = {k: 1e6 * t for k, t in getattr(it._b, "tune_times", {}).items()}
                if row["schedule"] == "flow":  # a block of BLOCK steps a launch, the node blocks staged once
                    row["frac_copy_staged"] = sps * it._tab.bytes_per_step(staged=BLOCK) / bw
                    staged = f"{100 * row['frac_copy_staged']:.0f} %"
            rows.append(row)
            lines.append(f"| {H} | {be} | {dev} | {sps:,.0f} | {nb / 1e6:.1f} | {row['gbs']:.0f} | "
                         f"{100 * row['frac_copy']:.0f} % | {staged} | {row['speedup']:,.0f} | {diff:.1e} |")
            print(lines[-1], flush=True)
    tuned = [f"H = {r['H']}: {r['schedule']}, {r['threads']}" for r in rows if "threads" in r]
    if tuned:
        lines += ["", "Warp CUDA schedule and threads per block used: " + ", ".join(tuned)]
        lines += [f"- H = {r['H']}, us a step as the tune timed them: "
                  + ", ".join(f"{k} {t:.2f}" for k, t in r["tune_us"].items()) for r in rows if r.get("tune_us")]
    text = "\n".join(lines) + "\n"
    print(text)
    if out:
        Path(out).write_text(text)
        Path(out).with_suffix(".json").write_text(json.dumps({"copy_bandwidth": bw, "rows": rows}, indent=1))


def axis_cut_cost(size, H: int, out: str | None) -> None:
    """dt gained and accuracy lost by ``kernels.axis_cut`` (frequency domain, cut vs uncut, same lumped mass)."""
    from flexwheel.kernels.axis_cut import cut_axis
    from flexwheel.model import instrumentation as ins
    from flexwheel.model.geometry import default_geometry
    from flexwheel.model.response import Tone, harmonic_response
    from flexwheel.model.system import assemble_model

    geo = default_geometry() if size is None else default_geometry().with_mesh(size=size)
    model = assemble_model(geo).lumped()
    t0 = time.perf_counter()
    cut, radii, dtc_cut = cut_axis(model, OMEGA, H)
    t_cut = time.perf_counter() - t0
    from flexwheel.kernels import make_integrator

    dtc = make_integrator(model, OMEGA, H).dt_critical
    tones = [Tone(1e5, 0.0, contact=c) for c in (0, 1)] + [Tone(2.5e4, 2 * np.pi * 100.0, contact=c) for c in (0, 1)]
    t = np.linspace(0.0, 2 * np.pi / OMEGA, 400)
    point = model.geometry.gauges[0]
    layout = ins.bridge_layout(16)
    res = {}
    for name, mdl in (("uncut", model), ("cut", cut)):
        r = harmonic_response(mdl, OMEGA, H, tones)
        amps = r.gauge_amplitudes(point, t)
        gain = ins.static_gain(mdl, point, layout, harmonics=H)
        qm = ins.measured_force(*ins.bridge_channels(amps, layout, 0.0), gain)
        res[name] = (amps, qm, r.displacement(t))
    a0, q0, u0 = res["uncut"]
    a1, q1, u1 = res["cut"]
    lines = [f"# Axis cut of high harmonics, default wheelset ({model.n} dofs), H = {H}, 300 km/h", "",
             f"cut_axis took {t_cut:.1f} s; dt = 0.9 x min dt_critical: uncut {0.9 * min(dtc.values()):.3e} s, "
             f"cut {0.9 * min(dtc_cut.values()):.3e} s", "",
             "| h | dt_critical uncut (s) | clamped r <= (m) | dt_critical cut (s) | max gauge-strain amplitude change / max amplitude |",
             "|---|---|---|---|---|"]
    scale = np.abs(a0).max()
    for h in range(H + 1):
        rc = f"{radii[h]:.4f}" if h in radii else "-"
        lines.append(f"| {h} | {dtc[h]:.3e} | {rc} | {dtc_cut[h]:.3e} | "
                     f"{np.abs(a1[:, h] - a0[:, h]).max() / scale:.1e} |")
    lines += ["", "Frequency-domain response to 100 kN + 25 kN at 100 Hz on both contacts, one revolution:",
              f"- gauge strain amplitudes (all harmonics): max change {np.abs(a1 - a0).max() / scale:.2e} of the largest",
              f"- Qm (16-gauge bridge): max change {np.abs(q1 - q0).max() / np.abs(q0).max():.2e} relative",
              f"- displacement (all dofs, harmonics): max change {np.abs(u1 - u0).max() / np.abs(u0).max():.2e} relative"]
    text = "\n".join(lines) + "\n"
    print(text)
    if out:
        Path(out).write_text(text)


def device_name(device: str) -> str:
    if device != "cuda":
        return "cpu"
    import warp as wp

    wp.init()
    return wp.get_device("cuda:0").name


def warp_variant(name: str) -> str:
    """--warp-variant's value, checked (argparse type)."""
    if name not in ("product", "graph", "flow", "split"):
        if not name.startswith("flow-"):
            raise argparse.ArgumentTypeError(f"{name!r}: expected product, graph, flow, flow-PATCH[+PATCH..] or split")
        try:
            patch_list(name[5:])
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    return name


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("prepare")
    a.add_argument("--out", default=".bench/default.npz")
    a.add_argument("--H", type=int, default=32)
    b = sub.add_parser("run")
    b.add_argument("--mesh", default=".bench/default.npz")
    b.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    b.add_argument("--backends", default="numpy,warp")
    b.add_argument("--H", default="8,16,32")
    b.add_argument("--out")
    b.add_argument("--warp-threads", type=int, default=None,
                   help="CUDA threads per block of the Warp step kernel (default: tuned, WarpBackend._tune)")
    b.add_argument("--warp-variant", default="product",
                   type=warp_variant,
                   help="product: schedule and block size tuned (WarpBackend._tune); graph: a step a launch in CUDA "
                   "graphs; flow: a block of steps a launch (flow_kernel); flow-NAME: flow with PATCHES[NAME] "
                   f"({', '.join(PATCHES)}; several joined by '+', e.g. flow-notile+acqrel); "
                   "split: the two-kernel candidate in benchmarks/warp_split.py")
    b.add_argument("--taichi-launch", default="graph", choices=["graph", "direct"],
                   help="graph: the product's (a block of steps as one ti.graph run); direct: a launch every UNROLL steps")
    c = sub.add_parser("axis-cut")
    c.add_argument("--size", type=float, default=None)
    c.add_argument("--H", type=int, default=32)
    c.add_argument("--out")
    args = p.parse_args(argv)
    if args.cmd == "axis-cut":
        axis_cut_cost(args.size, args.H, args.out)
    elif args.cmd == "prepare":
        prepare(args.out, args.H)
    else:
        run(args.mesh, args.device, args.backends.split(","), [int(x) for x in args.H.split(",")], args.out,
            args.warp_threads, args.warp_variant, args.taichi_launch)
    return 0


if __name__ == "__main__":
    sys.exit(main())
