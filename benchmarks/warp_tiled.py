"""A candidate Warp CUDA step with the neighbours' state staged in shared memory, for ``step_anatomy.py --tiles``.

The product's step reads each neighbour's state straight from global memory, a column index and then six
dependent loads a block: latency bound (kernels_h100.md). Here nodes go in patches of P consecutive nodes (compact
patches with ``step_anatomy.py --order hilbert``) and harmonics in chunks of kc; one thread block of
``Tiles.threads`` (P x kc rounded up to a warp) per (patch, chunk). The block first copies the chunk's state of
every node its patch's blocks touch (``Tiles.halo``, the patch's nodes included) into shared memory, loads that
are all independent of each other, then each thread walks its node's blocks reading the neighbours from shared
memory (``Tiles.local``: a block's column as a position in its patch's halo) and runs ``warp_backend.node_update``.
Stiffness damping (beta > 0) reads v from global memory, as the product does.

On the CPU Warp runs a kernel's threads one after another, so there each thread stages its block's whole halo
before its own force and the barrier is empty: the CPU result is the GPU's, which the tests check against the
product's step. The shared tile holds ``CAP`` float64 (47 KB, the static limit less Warp's own); ``tiles`` refuses a patch whose
halo does not fit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from flexwheel.kernels.warp_backend import F, I, block_apply, ld, ldi, node_force, node_update, vec6d

wp.set_module_options({"enable_backward": False})
CAP = 6016  # float64 of static shared memory a thread block: 48 KB less the 1 KB Warp's kernels keep for themselves


@wp.func_native(f"""
#if defined(__CUDA_ARCH__)
__shared__ double tile[{CAP}];
#else
static double tile[{CAP}];
#endif
if (store) tile[o] = y;
return tile[o];
""")
def shared(o: int, y: wp.float64, store: int) -> wp.float64:
    """The block's shared tile at o: stored y first if store != 0 (on the CPU a static array, threads being serial)."""
    ...


@wp.func_native("""
#if defined(__CUDA_ARCH__)
return lane;
#else
return 0;
#endif
""")
def stage_start(lane: int) -> int:
    """Where a thread starts copying the halo: at its lane on CUDA, at 0 on the CPU (the whole halo)."""
    ...


@wp.func_native("""
#if defined(__CUDA_ARCH__)
return threads;
#else
return 1;
#endif
""")
def stage_stride(threads: int) -> int:
    ...


@wp.func_native("""
#if defined(__CUDA_ARCH__)
__syncthreads();
#endif
return 0;
""")
def barrier(x: int) -> int:
    ...


@dataclass
class Tiles:
    P: int  # nodes a patch
    kc: int  # harmonics a chunk
    threads: int  # a thread block: P x kc rounded up to 32
    n_chunks: int
    hptr: np.ndarray  # (n_patches + 1,) int32
    halo: np.ndarray  # nodes whose state a patch's blocks read, sorted, patch after patch (int32)
    local: np.ndarray  # (n_blocks,) int32: a block's column as a position in its patch's halo

    @property
    def n_patches(self) -> int:
        return len(self.hptr) - 1


def tiles(bptr: np.ndarray, bcol: np.ndarray, nh: int, P: int, kc: int) -> Tiles:
    """The patches' halos and local columns of node blocks (bptr, bcol); ValueError if a halo's chunk of state
    (halo nodes x 6 x kc float64) does not fit the shared tile."""
    if P < 1 or kc < 1:
        raise ValueError(f"tiles: expected P >= 1 and kc >= 1, got P={P}, kc={kc}")
    kc = min(kc, nh)
    N = len(bptr) - 1
    hptr, halo, local = [0], [], np.empty(len(bcol), dtype=np.int32)
    for a in range(0, N, P):
        s, e = bptr[a], bptr[min(N, a + P)]
        h = np.unique(bcol[s:e])
        local[s:e] = np.searchsorted(h, bcol[s:e])
        halo.append(h)
        hptr.append(hptr[-1] + len(h))
    worst = max(len(h) for h in halo) * 6 * kc
    if worst > CAP:
        raise ValueError(f"tiles: a patch of {P} nodes reads {worst // (6 * kc)} nodes' state, {worst} float64 "
                         f"for {kc} harmonics, more than the {CAP} of the shared tile; use a smaller P or kc")
    return Tiles(P, kc, -(-P * kc // 32) * 32, -(-nh // kc), np.array(hptr, dtype=np.int32),
                 np.concatenate(halo).astype(np.int32), local)


@wp.func
def tile_force(i: int, kk: int, w: int, h: wp.float64, bptr: I, local: I, bval: F):
    """K_h [P~; P-] of node i for the chunk's harmonic kk (of w) from the neighbours' state in the shared tile
    (position ((column x 6 + component) x w + kk)), blocks four at a time as ``warp_backend.node_force``."""
    h2 = h * h
    f = vec6d()
    b = int(ldi(bptr, i))
    e = int(ldi(bptr, i + 1))
    while b + 3 < e:
        f = f + (tile_block(b, kk, w, h, h2, local, bval) + tile_block(b + 1, kk, w, h, h2, local, bval)) + (
            tile_block(b + 2, kk, w, h, h2, local, bval) + tile_block(b + 3, kk, w, h, h2, local, bval))
        b = b + 4
    while b < e:
        f = f + tile_block(b, kk, w, h, h2, local, bval)
        b = b + 1
    return f


@wp.func
def tile_block(b: int, kk: int, w: int, h: wp.float64, h2: wp.float64, local: I, bval: F):
    o = 6 * w * ldi(local, b) + kk
    z = wp.float64(0.0)
    return block_apply(b, h, h2, bval, vec6d(shared(o, z, 0), shared(o + w, z, 0), shared(o + 2 * w, z, 0),
                                             shared(o + 3 * w, z, 0), shared(o + 4 * w, z, 0),
                                             shared(o + 5 * w, z, 0)))


@wp.kernel
def tiled_kernel(n_nodes: int, P: int, kc: int, threads: int, n_chunks: int, hptr: I, halo: I, local: I,
                 j: int, nh: int, bptr: I, bcol: I, bval: F, uh_in: F, v_in: F, uh_out: F, v_out: F, mass: F,
                 cls: I, Av: F, Af: F, D6: F, hval: F, load_index: I, load_table: F, forces: F, taus: F, fc0: F,
                 omega: wp.float64, dt: wp.float64, beta: wp.float64, lagrangian: int, nq: int, flag: I):
    """Step j of (patch, chunk) thread blocks: stage the halo's chunk of u_{n+1/2}, then force and update."""
    t = wp.tid()
    blk = t / threads
    lane = t - threads * blk
    p = blk / n_chunks
    k0 = (blk - n_chunks * p) * kc
    w = wp.min(kc, nh - k0)
    ip = lane / w
    kk = lane - w * ip
    i = p * P + ip
    h0 = ldi(hptr, p)
    size = (ldi(hptr, p + 1) - h0) * 6 * w
    q = stage_start(lane)
    step = stage_stride(threads)
    while q < size:
        jn = q / (6 * w)
        r = q - 6 * w * jn
        comp = r / w
        shared(q, ld(uh_in, 6 * nh * ldi(halo, h0 + jn) + comp * nh + k0 + r - w * comp), 1)
        q = q + step
    barrier(0)
    if ip < P and i < n_nodes:
        k = k0 + kk
        h = ld(hval, k)
        f6 = tile_force(i, kk, w, h, bptr, local, bval)
        if beta > wp.float64(0.0):
            f6 = f6 + beta * node_force(i, k, nh, h, bptr, bcol, bval, v_in)
        node_update(i, k, j, nh, f6, uh_in, v_in, uh_out, v_out, mass, cls, Av, Af, D6, hval, load_index,
                    load_table, forces, taus, fc0, omega, dt, lagrangian, nq, flag)
    barrier(0)  # the tile is reused by the block's next pass of Warp's grid-stride loop, should there be one
