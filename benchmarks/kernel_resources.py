"""Registers and stack of the Warp CUDA step kernels, compiled here for sm_90 (H100/H200); no GPU needed.

    python benchmarks/kernel_resources.py [--arch 90]

Warp compiles each module ahead of time with its own NVRTC (``wp.compile_aot_module``) to a cubin; the
registers per thread are read from the cubin's ``.nv.info`` attributes (EIATTR_REGCOUNT), the resident warps per
SM follow from the 64 K registers of an SM (allocation in units of 8 registers a thread, whole blocks)."""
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


def warps_per_sm(registers: int, threads: int, max_warps: int = 64, regs_per_sm: int = 65536) -> int:
    per_warp = 32 * ((registers + 7) // 8 * 8)
    blocks = regs_per_sm // (per_warp * (threads // 32))
    return min(max_warps, blocks * threads // 32)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--arch", type=int, default=90)
    args = p.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    wp.init()
    sys.path.insert(0, str(Path(__file__).parent))
    import warp_split

    import flexwheel.kernels.warp_backend as fused

    print(f"Warp {wp.config.version}, sm_{args.arch}; warps/SM at 256 | 128 threads a block (64 K registers an SM)\n")
    print("| module | kernel | registers | stack (B) | warps/SM (256) | warps/SM (128) |\n|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for mod in (fused, warp_split):
            for cubin in wp.compile_aot_module(mod, arch=args.arch, module_dir=d, use_ptx=False):
                for name, r in sorted(cubin_resources(Path(cubin)).items()):
                    kernel = name.split("_cuda_kernel_forward")[0].rsplit("_", 1)[0]
                    if kernel == "block_kernel":  # the CPU path's kernel, compiled for CUDA too
                        continue
                    print(f"| {mod.__name__.rsplit('.', 1)[-1]} | {kernel} | {r['registers']} | {r.get('stack', 0)} | "
                          f"{warps_per_sm(r['registers'], 256)} | {warps_per_sm(r['registers'], 128)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
