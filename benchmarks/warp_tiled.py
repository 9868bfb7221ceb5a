"""A candidate Warp CUDA step with the neighbours' state staged in shared memory, for ``step_anatomy.py --tiles``.

The product's step reads each neighbour's state straight from global memory, a column index and then six
dependent loads a block: latency bound (kernels_h100.md). Here nodes go in patches of P consecutive nodes (compact
patches with ``step_anatomy.py --order hilbert``) and harmonics in chunks of kc; one thread block of
``Tiles.threads`` (P x kc rounded up to a warp) per (patch, chunk). The block first copies the chunk's state of
every node its patch's blocks touch (``Tiles.halo``, the patch's nodes included) into shared memory, loads that
are all independent of each other, then each thread walks its node's blocks reading the neighbours from shared
memory (``Tiles.local``: a block's column as a position in its patch's halo) and runs ``warp_backend.node_update``.
With ``tiles(..., blocks=True)`` the thread block also copies its patch's node-block values (contiguous, 12 a node
block) into the tile after the halo's state and the threads read them from there (``warp_backend.block_values_apply``),
not from global memory. Stiffness damping (beta > 0) reads v and the block values from global memory, as the product
does.

On the CPU Warp runs a kernel's threads one after another, so there each thread stages its block's whole halo
before its own force and the barrier is empty: the CPU result is the GPU's, which the tests check against the
product's step. The shared tile holds ``CAP`` float64 (47 KB, the static limit less Warp's own); ``tiles`` refuses a
patch whose halo's state (and block values) do not fit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from flexwheel.kernels.warp_backend import (F, I, block_apply, block_values_apply, ld, ldi, node_force, node_update,
                                            vec6d)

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
    blocks: bool  # the patch's block values staged in the tile too, after the halo's state

    @property
    def n_patches(self) -> int:
        return len(self.hptr) - 1


def tiles(bptr: np.ndarray, bcol: np.ndarray, nh: int, P: int, kc: int, blocks: bool = False) -> Tiles:
    """The patches' halos and local columns of node blocks (bptr, bcol); ValueError if a halo's chunk of state
    (halo nodes x 6 x kc float64), with ``blocks`` plus the patch's block values (12 float64 a block), does not fit
    the shared tile."""
    if P < 1 or kc < 1:
        raise ValueError(f"tiles: expected P >= 1 and kc >= 1, got P={P}, kc={kc}")
    kc = min(kc, nh)
    N = len(bptr) - 1
    hptr, halo, local, need = [0], [], np.empty(len(bcol), dtype=np.int32), []
    for a in range(0, N, P):
        s, e = bptr[a], bptr[min(N, a + P)]
        h = np.unique(bcol[s:e])
        local[s:e] = np.searchsorted(h, bcol[s:e])
        halo.append(h)
        hptr.append(hptr[-1] + len(h))
        need.append((len(h) * 6 * kc, 12 * (e - s) if blocks else 0))
    state, values = max(need, key=sum)
    if state + values > CAP:
        what = f"{state // (6 * kc)} nodes' state, {state} float64 for {kc} harmonics"
        if blocks:
            what += f", and {values // 12} node blocks' values, {values} float64 ({state + values} in all)"
        raise ValueError(f"tiles: a patch of {P} nodes reads {what}, more than the {CAP} of the shared tile; use a "
                         f"smaller P or kc{' or no block staging' if blocks else ''}")
    return Tiles(P, kc, -(-P * kc // 32) * 32, -(-nh // kc), np.array(hptr, dtype=np.int32),
                 np.concatenate(halo).astype(np.int32), local, blocks)


@wp.func
def tile_force(i: int, kk: int, w: int, h: wp.float64, bptr: I, local: I, bval: F, staged: int, bo: int):
    """K_h [P~; P-] of node i for the chunk's harmonic kk (of w) from the neighbours' state in the shared tile
    (position ((column x 6 + component) x w + kk)), blocks four at a time as ``warp_backend.node_force``; block b's
    values from the tile at bo + 12 b if staged != 0, else from bval."""
    h2 = h * h
    f = vec6d()
    b = int(ldi(bptr, i))
    e = int(ldi(bptr, i + 1))
    while b + 3 < e:
        f0 = tile_block(b, kk, w, h, h2, local, bval, staged, bo)
        f1 = tile_block(b + 1, kk, w, h, h2, local, bval, staged, bo)
        f2 = tile_block(b + 2, kk, w, h, h2, local, bval, staged, bo)
        f3 = tile_block(b + 3, kk, w, h, h2, local, bval, staged, bo)
        f = f + (f0 + f1) + (f2 + f3)
        b = b + 4
    while b < e:
        f = f + tile_block(b, kk, w, h, h2, local, bval, staged, bo)
        b = b + 1
    return f


@wp.func
def tile_block(b: int, kk: int, w: int, h: wp.float64, h2: wp.float64, local: I, bval: F, staged: int, bo: int):
    o = 6 * w * ldi(local, b) + kk
    z = wp.float64(0.0)
    x = vec6d(shared(o, z, 0), shared(o + w, z, 0), shared(o + 2 * w, z, 0), shared(o + 3 * w, z, 0),
              shared(o + 4 * w, z, 0), shared(o + 5 * w, z, 0))
    if staged == 0:
        return block_apply(b, h, h2, bval, x)
    q = bo + 12 * b
    return block_values_apply(h, h2, shared(q, z, 0), shared(q + 1, z, 0), shared(q + 2, z, 0), shared(q + 3, z, 0),
                              shared(q + 4, z, 0), shared(q + 5, z, 0), shared(q + 6, z, 0), shared(q + 7, z, 0),
                              shared(q + 8, z, 0), shared(q + 9, z, 0), shared(q + 10, z, 0), shared(q + 11, z, 0), x)


@wp.kernel
def tiled_kernel(n_nodes: int, P: int, kc: int, threads: int, n_chunks: int, stage_blocks: int, hptr: I, halo: I,
                 local: I, j: int, nh: int, bptr: I, bcol: I, bval: F, uh_in: F, v_in: F, uh_out: F, v_out: F,
                 mass: F, cls: I, Af: F, hval: F, load_index: I, load_table: F, forces: F, taus: F,
                 fc0: F, omega: wp.float64, dt: wp.float64, beta: wp.float64, lagrangian: int, nq: int, flag: I):
    """Step j of (patch, chunk) thread blocks: stage the halo's chunk of u_{n+1/2} (and with stage_blocks != 0 the
    patch's block values after it), then force and update."""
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
    bo = int(0)  # block b's values at bo + 12 b in the tile when staged
    if stage_blocks != 0:
        v0 = 12 * ldi(bptr, P * p)
        nv = 12 * ldi(bptr, wp.min(n_nodes, P * p + P)) - v0
        q = stage_start(lane)
        while q < nv:
            shared(size + q, ld(bval, v0 + q), 1)
            q = q + step
        bo = size - v0
    barrier(0)
    if ip < P and i < n_nodes:
        k = k0 + kk
        h = ld(hval, k)
        f6 = tile_force(i, kk, w, h, bptr, local, bval, stage_blocks, bo)
        if beta > wp.float64(0.0):
            f6 = f6 + beta * node_force(i, k, nh, h, bptr, bcol, bval, v_in)
        node_update(i, k, j, nh, f6, uh_in, v_in, uh_out, v_out, mass, cls, Af, hval, load_index,
                    load_table, forces, taus, fc0, omega, dt, lagrangian, nq, flag)
    barrier(0)  # the tile is reused by the block's next pass of Warp's grid-stride loop, should there be one
