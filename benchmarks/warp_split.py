"""A candidate layout of the Warp CUDA step, for ``bench_kernels.py run --warp-variant split``: two kernels a step.

``force_kernel`` runs one thread per (dof row, harmonic), three times the threads of the fused kernel and
56 registers a thread instead of 96 (sm_90, ``kernel_resources.py``), writing K_h u (+ beta K_h v) to a buffer R;
``kick_kernel`` then applies ``warp_backend.node_update`` per (node, harmonic). It moves R once more (written and
read: half the state's bytes again) in exchange for more threads in flight on the force. Same arithmetic as the
fused kernel (tests/test_kernels.py checks it against the NumPy reference on the CPU).
"""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwheel.kernels.warp_backend import WarpBackend, node6, node_update

F = wp.array(dtype=wp.float64)
I = wp.array(dtype=wp.int32)
# per block and row: [A_d, C_d, a, s1, s2] (A and C on the row's own component, a on b, S on c and on b);
# components (self, b, c): row r (r, z, theta), row theta (theta, r, z), row z (z, r, theta)
ROW_ENTRIES = ((0, 5, 1, 8, None), (4, 6, None, 10, 9), (3, 7, 2, 11, None))


def row_values(bval: np.ndarray) -> np.ndarray:
    """(n_blocks, 12) node-block values (``operators.BLOCK_ENTRIES``) -> (n_blocks, 3 rows, 5) ROW_ENTRIES."""
    out = np.zeros((len(bval), 3, 5))
    for r, cols in enumerate(ROW_ENTRIES):
        for q, c in enumerate(cols):
            if c is not None:
                out[:, r, q] = bval[:, c]
    return out


@wp.func
def row_block(b: int, k: int, nh: int, c: int, ca: int, cb: int, cc: int, h: wp.float64, h2: wp.float64,
              bcol: I, rval: F, x: F):
    o = 6 * nh * bcol[b] + k
    q = 15 * b + 5 * c
    d = rval[q] + h2 * rval[q + 1]
    a = rval[q + 2]
    s1 = h * rval[q + 3]
    s2 = h * rval[q + 4]
    xac = x[o + ca]
    xas = x[o + ca + nh]
    xbc = x[o + cb]
    xbs = x[o + cb + nh]
    xcc = x[o + cc]
    xcs = x[o + cc + nh]
    return wp.vec2d(d * xac + a * xbc + s1 * xcs + s2 * xbs, d * xas + a * xbs - s1 * xcc - s2 * xbc)


@wp.func
def row_force(r: int, k: int, nh: int, h: wp.float64, bptr: I, bcol: I, rval: F, x: F):
    """Row r (dof 3 i + c) of K_h [P~; P-], cos and sin, harmonic k; two blocks at a time."""
    i = r / 3
    c = r - 3 * i
    ca = 2 * c * nh
    cb = 0
    cc = 2 * nh
    if c == 0:
        cb = 4 * nh
    if c == 1:
        cc = 4 * nh
    h2 = h * h
    f = wp.vec2d()
    b = int(bptr[i])
    e = int(bptr[i + 1])
    while b + 1 < e:
        f = f + (row_block(b, k, nh, c, ca, cb, cc, h, h2, bcol, rval, x)
                 + row_block(b + 1, k, nh, c, ca, cb, cc, h, h2, bcol, rval, x))
        b = b + 2
    while b < e:
        f = f + row_block(b, k, nh, c, ca, cb, cc, h, h2, bcol, rval, x)
        b = b + 1
    return f


@wp.kernel
def force_kernel(nh: int, bptr: I, bcol: I, rval: F, hval: F, u: F, v: F, beta: wp.float64, R: F):
    t = wp.tid()
    r = t / nh
    k = t - nh * r
    h = hval[k]
    f = row_force(r, k, nh, h, bptr, bcol, rval, u)
    if beta > wp.float64(0.0):
        f = f + beta * row_force(r, k, nh, h, bptr, bcol, rval, v)
    R[2 * nh * r + k] = f[0]
    R[2 * nh * r + nh + k] = f[1]


@wp.kernel
def kick_kernel(j: int, nh: int, R: F, uh_in: F, v_in: F, uh_out: F, v_out: F, mass: F, cls: I,
                Af: F, hval: F, load_index: I, load_table: F, forces: F, taus: F, fc0: F, omega: wp.float64,
                dt: wp.float64, lagrangian: int, nq: int, flag: I):
    t = wp.tid()
    i = t / nh
    k = t - nh * i
    node_update(i, k, j, nh, node6(R, 6 * nh * i + k, nh), uh_in, v_in, uh_out, v_out, mass, cls, Af,
                hval, load_index, load_table, forces, taus, fc0, omega, dt, lagrangian, nq, flag)


class SplitBackend(WarpBackend):
    """WarpBackend with the step as force_kernel + kick_kernel (every device; the CPU launches them per step)."""

    schedule = "graph"  # a step a launch (_launch), replayed in CUDA graphs

    def __init__(self, tab, device):
        super().__init__(tab, device)
        self.rval = wp.array(row_values(self.nodes.bval).ravel(), dtype=wp.float64, device=self.device)
        self.R = wp.zeros(6 * tab.n_nodes * tab.nh, dtype=wp.float64, device=self.device)

    def _launch(self, j):
        src, dst = self.bufs[self.cur], self.bufs[1 - self.cur]
        c, nh = self.const, self.tab.nh
        omega, dt, beta, lagrangian, nq = self.scalars
        wp.launch(force_kernel, dim=3 * self.tab.n_nodes * nh, device=self.device, block_dim=self.threads,
                  inputs=[nh, c["bptr"], c["bcol"], self.rval, c["hval"], src[0], src[1], beta, self.R])
        wp.launch(kick_kernel, dim=self.tab.n_nodes * nh, device=self.device, block_dim=self.threads,
                  inputs=[j, nh, self.R, src[0], src[1], dst[0], dst[1], c["mass"], c["cls"],
                          c["Af"], c["hval"], c["load_index"], c["load_table"], self.forces, self.taus,
                          self.fc0, omega, dt, lagrangian, nq, self.flag])
        self.cur = 1 - self.cur

    def _advance_cpu(self, m):
        for j in range(m):
            self._launch(j)
