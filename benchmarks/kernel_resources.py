"""Registers and stack of the Warp CUDA step kernels, compiled here for sm_90 (H100/H200); no GPU needed.

    python benchmarks/kernel_resources.py [--arch 90] [--mesh .bench/default.npz --H 8,16,32]

Warp compiles each module ahead of time with its own NVRTC (``wp.compile_aot_module``) to a cubin; the
registers per thread are read from the cubin's ``.nv.info`` attributes (EIATTR_REGCOUNT), the resident warps per
SM follow from the 64 K registers of an SM (allocation in units of 8 registers a thread, whole blocks).
With ``--mesh``: how evenly the node order (``operators.node_order``) loads a warp of (node, harmonic) threads,
as the block-iterations the warps run (each its slowest thread's) over the fewest (each thread's own), for the
product's curve alone (window 1) and with its windows, and the mean distance of a block's two nodes; and the
chain of dependent global loads a warp's force loop waits for (``load_chains``)."""
from __future__ import annotations

import argparse
import struct
import sys
import tempfile
from pathlib import Path

REGCOUNT, FRAME_SIZE = 0x2F, 0x11  # EIATTR codes in .nv.info


def cubin_resources(path: Path) -> dict:
    """{kernel: {"registers": n, "stack": bytes}} of the entry points in a CUDA ELF cubin."""
    b = path.read_bytes()
    if b[:4] != b"\x7fELF" or b[4] != 2:
        raise ValueError(f"{path}: not a 64-bit ELF cubin")
    shoff, = struct.unpack_from("<Q", b, 0x28)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", b, 0x3A)
    secs = [struct.unpack_from("<IIQQQQIIQQ", b, shoff + i * shentsize) for i in range(shnum)]

    def cstr(off):
        return b[off:b.index(b"\0", off)].decode()

    names = [cstr(secs[shstrndx][4] + s[0]) for s in secs]
    symtab, strtab = secs[names.index(".symtab")], secs[names.index(".strtab")]

    def symbol(i):
        return cstr(strtab[4] + struct.unpack_from("<I", b, symtab[4] + 24 * i)[0])

    out: dict = {}
    info = secs[names.index(".nv.info")]
    o, end = info[4], info[4] + info[5]
    while o < end:
        fmt, attr = b[o], b[o + 1]
        if fmt == 1:  # EIFMT_NVAL
            o += 2
        elif fmt == 3:  # EIFMT_HVAL
            o += 4
        else:  # EIFMT_SVAL: u16 size, then (symbol, value) for the attributes read here
            size, = struct.unpack_from("<H", b, o + 2)
            if attr in (REGCOUNT, FRAME_SIZE):
                sym, val = struct.unpack_from("<II", b, o + 4)
                name = symbol(sym)
                if name.endswith("_cuda_kernel_forward"):
                    out.setdefault(name, {})["registers" if attr == REGCOUNT else "stack"] = val
            o += 4 + size
    return out


def ptx_counts(path: Path, kernel: str) -> dict:
    """Instructions in the PTX of an entry point whose name starts with ``kernel``: all, global loads, float64
    arithmetic, integer and address arithmetic (.s32/.u32/.b32/.s64/.u64/.b64 ops other than loads and stores)."""
    text = path.read_text()
    start = text.index(f".entry {kernel}")
    body = text[text.index("{", start):text.index("\n}", start)]
    words = [ln.split() for ln in body.splitlines()
             if ln.startswith("\t") and ln.strip() and not ln.strip().startswith(("//", ".", "{", "}", "$"))]
    ops = [w[1] if w[0].startswith("@") else w[0] for w in words]  # a predicated instruction by its opcode
    memory = [o for o in ops if o.startswith(("ld.", "st."))]
    return dict(all=len(ops), global_loads=sum(o.startswith("ld.global") for o in memory),
                f64=sum(o.endswith(".f64") for o in ops if o not in memory),
                integer=sum(o.rsplit(".", 1)[-1] in ("s32", "u32", "b32", "s64", "u64", "b64")
                            for o in ops if not o.startswith(("ld.", "st.", "setp", "selp"))))


def warps_per_sm(registers: int, threads: int, max_warps: int = 64, regs_per_sm: int = 65536) -> int:
    per_warp = 32 * ((registers + 7) // 8 * 8)
    blocks = regs_per_sm // (per_warp * (threads // 32))
    return min(max_warps, blocks * threads // 32)


def warp_balance(model, H: int, window: int, warp: int = 32) -> tuple[float, float]:
    """(block-iterations of the warps / the fewest, mean |row - column| node distance of the blocks)."""
    import numpy as np

    from flexwheel.kernels.operators import kernel_inputs, node_blocks, node_order, step_tables

    hs = list(range(H + 1))
    tab = step_tables(kernel_inputs(model, hs), hs, 1.0, "lagrangian", 1e-6, 0.0, 0.0)
    bptr, bcol, _ = node_blocks(tab, node_order(tab, window))
    count = np.diff(bptr)
    threads = np.repeat(count, H + 1)
    pad = np.zeros(-(-len(threads) // warp) * warp, dtype=count.dtype)
    pad[:len(threads)] = threads
    rows = np.repeat(np.arange(len(count)), count)
    return float(pad.reshape(-1, warp).max(axis=1).sum() * warp / threads.sum()), float(np.abs(rows - bcol).mean())


def chains(nb) -> dict:
    """Dependent global loads of a force loop over nb blocks (an array, per node): the product's (four blocks a
    round while four remain, then one; a column index and then the neighbour's state each round) and
    ``step_anatomy.ahead_force``'s (a4 / a2: the columns a round ahead, one load a round after the first column)."""
    return {"product": 2 * (nb // 4 + nb % 4), "a4": 1 + -(-nb // 4), "a2": 1 + -(-nb // 2)}


def load_chains(model, H: int, warp: int = 32) -> dict:
    """``chains`` in the product's node order, the mean over the warps of (node, harmonic) threads of each warp's
    slowest thread."""
    import numpy as np

    from flexwheel.kernels.operators import kernel_inputs, node_blocks, node_order, step_tables

    hs = list(range(H + 1))
    tab = step_tables(kernel_inputs(model, hs), hs, 1.0, "lagrangian", 1e-6, 0.0, 0.0)
    out = {}
    for name, chain in chains(np.diff(node_blocks(tab, node_order(tab))[0])).items():
        t = np.repeat(chain, H + 1)
        pad = np.zeros(-(-len(t) // warp) * warp, dtype=t.dtype)
        pad[:len(t)] = t
        out[name] = float(pad.reshape(-1, warp).max(axis=1).mean())
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--arch", type=int, default=90)
    p.add_argument("--mesh", help="a mesh saved by bench_kernels.py prepare: also the warp balance of the node order")
    p.add_argument("--H", default="8,16,32")
    args = p.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    wp.init()
    sys.path.insert(0, str(Path(__file__).parent))
    import warp_split
    import warp_tiled

    import flexwheel.kernels.warp_backend as fused

    print(f"Warp {wp.config.version}, sm_{args.arch}; warps/SM at 256 | 128 threads a block (64 K registers an SM)\n")
    print("| module | kernel | registers | stack (B) | warps/SM (256) | warps/SM (128) |\n|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for mod in (fused, warp_split, warp_tiled):
            for cubin in wp.compile_aot_module(mod, arch=args.arch, module_dir=d, use_ptx=False):
                for name, r in sorted(cubin_resources(Path(cubin)).items()):
                    kernel = name.split("_cuda_kernel_forward")[0].rsplit("_", 1)[0]
                    if kernel == "block_kernel":  # the CPU path's kernel, compiled for CUDA too
                        continue
                    print(f"| {mod.__name__.rsplit('.', 1)[-1]} | {kernel} | {r['registers']} | {r.get('stack', 0)} | "
                          f"{warps_per_sm(r['registers'], 256)} | {warps_per_sm(r['registers'], 128)} |")
    with tempfile.TemporaryDirectory() as d:
        ptx = wp.compile_aot_module(fused, arch=args.arch, module_dir=d, use_ptx=True)[0]
        c = ptx_counts(Path(ptx), "step_kernel")
        print(f"\nPTX of warp_backend.step_kernel: {c['all']} instructions, {c['global_loads']} global loads, "
              f"{c['f64']} float64 arithmetic, {c['integer']} integer and address arithmetic")
    if args.mesh:
        from bench_kernels import load_model
        from flexwheel.kernels.operators import NODE_WINDOW

        model, _ = load_model(args.mesh)
        print(f"\n| H | window | warp block-iterations / fewest | mean node distance of a block |\n|---|---|---|---|")
        for H in (int(h) for h in args.H.split(",")):
            for w in (1, NODE_WINDOW):
                ratio, dist = warp_balance(model, H, w)
                print(f"| {H} | {w} | {ratio:.3f} | {dist:.1f} |")
        print("\n| H | dependent loads of the force loop a warp: product | a4 | a2 |\n|---|---|---|---|")
        for H in (int(h) for h in args.H.split(",")):
            c = load_chains(model, H)
            print(f"| {H} | {c['product']:.2f} | {c['a4']:.2f} | {c['a2']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
