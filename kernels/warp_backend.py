"""Warp backend (devices 'cpu' and 'cuda'): one kernel thread per (node, harmonic), float64.

The union CSR of A, C, S is regrouped into 3x3 node blocks (``node_blocks``: ~11 blocks a node on the default
wheelset, each [A | C | S] in 27 consecutive values). A thread walks its node's blocks once (``node_force``: the
(A + h^2 C) and h S terms of K_h on the cos/sin pair of all three rows), adds the lumped per-node terms, and
applies the implicit-midpoint kick and the drift (``operators``): v' = Av v + dt/m Af R,
u_{n+3/2} = u_{n+1/2} + dt v'. Threads of one node are consecutive harmonics, so their block loads are one
broadcast each, their state loads x[j, k] are contiguous, and the per-harmonic 6x6 tables are stored harmonic
fastest (``harmonic_minor``) for the same reason.
The state (u_{n+1/2}, v_n) ping-pongs between two buffer pairs, so one launch is one step. On CUDA a block
of steps is captured once into a graph (wp.ScopedCapture) and replayed; on the CPU one launch of a serial
kernel runs the whole block (Warp runs CPU kernel threads serially anyway). Every thread flags a
non-finite or overflowing value, so the per-block check reads one int.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from .integrator import BLOCK, LIMIT, padded_block
from .operators import StepTables

wp.config.quiet = True
wp.set_module_options({"enable_backward": False})
vec6d = wp.types.vector(length=6, dtype=wp.float64)
vec3d = wp.vec3d
WLIMIT = wp.constant(wp.float64(LIMIT))


def node_blocks(tab: StepTables):
    """(bptr, bcol, bval): the union CSR of A, C, S regrouped into 3x3 node blocks (block-CSR over nodes).

    bval holds per block [A (9) | C (9) | S (9)], each row-major; entries outside the union pattern are 0."""
    N = tab.n_nodes
    rows = np.repeat(np.arange(3 * N, dtype=np.int64), np.diff(tab.indptr))
    cols = tab.indices.astype(np.int64)
    keys, block = np.unique((rows // 3) * N + cols // 3, return_inverse=True)
    bptr = np.searchsorted(keys // N, np.arange(N + 1)).astype(np.int32)
    bval = np.zeros((len(keys), 3, 9))
    loc = 3 * (rows % 3) + cols % 3
    for m, vals in enumerate((tab.a, tab.c, tab.s)):
        bval[block, m, loc] = vals
    return bptr, (keys % N).astype(np.int32), bval.ravel()


def harmonic_minor(M: np.ndarray) -> np.ndarray:
    """(ncls, nh, 6, 6) per-class, per-harmonic 6x6 tables -> flat (ncls, 36, nh): the harmonic index fastest, so
    the threads of a node (consecutive harmonics) read consecutive addresses."""
    return np.ascontiguousarray(M.reshape(M.shape[0], M.shape[1], 36).transpose(0, 2, 1)).ravel()


@wp.func
def block_row(bval: wp.array(dtype=wp.float64), q: int, h: wp.float64, xc: vec3d, xs: vec3d):
    """Row (offset q in a block) of (A + h^2 C, h S) on a neighbour's cos/sin 3-vectors: the K_h pair terms."""
    d = vec3d(bval[q], bval[q + 1], bval[q + 2]) + (h * h) * vec3d(bval[q + 9], bval[q + 10], bval[q + 11])
    e = h * vec3d(bval[q + 18], bval[q + 19], bval[q + 20])
    return wp.vec2d(wp.dot(d, xc) + wp.dot(e, xs), wp.dot(d, xs) - wp.dot(e, xc))


@wp.func
def node_force(i: int, k: int, h: wp.float64, bptr: wp.array(dtype=wp.int32), bcol: wp.array(dtype=wp.int32),
               bval: wp.array(dtype=wp.float64), x: wp.array3d(dtype=wp.float64)):
    """K_h [P~; P-] on node i's 6-vector [r~, theta~, z~, r-, theta-, z-] for harmonic k: one pass of its blocks."""
    f0 = wp.vec2d()
    f1 = wp.vec2d()
    f2 = wp.vec2d()
    for b in range(bptr[i], bptr[i + 1]):
        j = 3 * bcol[b]
        xc = vec3d(x[j, k, 0], x[j + 1, k, 0], x[j + 2, k, 0])
        xs = vec3d(x[j, k, 1], x[j + 1, k, 1], x[j + 2, k, 1])
        q = 27 * b
        f0 = f0 + block_row(bval, q, h, xc, xs)
        f1 = f1 + block_row(bval, q + 3, h, xc, xs)
        f2 = f2 + block_row(bval, q + 6, h, xc, xs)
    return vec6d(f0[0], f1[0], f2[0], f0[1], f1[1], f2[1])


@wp.func
def node6(x: wp.array3d(dtype=wp.float64), i: int, k: int):
    return vec6d(x[3 * i, k, 0], x[3 * i + 1, k, 0], x[3 * i + 2, k, 0], x[3 * i, k, 1], x[3 * i + 1, k, 1],
                 x[3 * i + 2, k, 1])


@wp.func
def store6(x: wp.array3d(dtype=wp.float64), i: int, k: int, y: vec6d):
    x[3 * i, k, 0] = y[0]
    x[3 * i + 1, k, 0] = y[1]
    x[3 * i + 2, k, 0] = y[2]
    x[3 * i, k, 1] = y[3]
    x[3 * i + 1, k, 1] = y[4]
    x[3 * i + 2, k, 1] = y[5]


@wp.func
def row6(M: wp.array(dtype=wp.float64), base: int, st: int, y: vec6d):
    return (M[base] * y[0] + M[base + st] * y[1] + M[base + 2 * st] * y[2] + M[base + 3 * st] * y[3]
            + M[base + 4 * st] * y[4] + M[base + 5 * st] * y[5])


@wp.func
def matvec6(M: wp.array(dtype=wp.float64), base: int, st: int, y: vec6d):
    """(6x6 matrix of M, element (r, c) at base + (6 r + c) st) @ y, element by element."""
    return vec6d(row6(M, base, st, y), row6(M, base + 6 * st, st, y), row6(M, base + 12 * st, st, y),
                 row6(M, base + 18 * st, st, y), row6(M, base + 24 * st, st, y), row6(M, base + 30 * st, st, y))


@wp.func
def bad6(y: vec6d):
    b = int(0)
    for q in range(6):
        if not (wp.abs(y[q]) < WLIMIT):
            b = 1
    return b


@wp.func
def node_step(i: int, k: int, j: int,
              bptr: wp.array(dtype=wp.int32), bcol: wp.array(dtype=wp.int32), bval: wp.array(dtype=wp.float64),
              uh_in: wp.array3d(dtype=wp.float64), v_in: wp.array3d(dtype=wp.float64),
              uh_out: wp.array3d(dtype=wp.float64), v_out: wp.array3d(dtype=wp.float64),
              mass: wp.array(dtype=wp.float64), cls: wp.array2d(dtype=wp.int32),
              Av: wp.array(dtype=wp.float64), Af: wp.array(dtype=wp.float64), D6: wp.array(dtype=wp.float64),
              hval: wp.array(dtype=wp.float64), load_index: wp.array(dtype=wp.int32),
              load_table: wp.array3d(dtype=wp.float64), forces: wp.array2d(dtype=wp.float64),
              taus: wp.array(dtype=wp.float64), fc0: wp.array(dtype=wp.float64),
              omega: wp.float64, dt: wp.float64, beta: wp.float64, lagrangian: int, nq: int,
              flag: wp.array(dtype=wp.int32)):
    h = hval[k]
    nh = hval.shape[0]
    u6 = node6(uh_in, i, k)
    v6 = node6(v_in, i, k)
    m = mass[i]
    r6 = -node_force(i, k, h, bptr, bcol, bval, uh_in) - m * matvec6(D6, k, nh, u6)
    if beta > wp.float64(0.0):
        r6 = r6 - beta * node_force(i, k, h, bptr, bcol, bval, v_in)
    li = load_index[i]
    if li >= 0:
        fr = wp.float64(0.0)
        ft = wp.float64(0.0)
        fz = wp.float64(0.0)
        for q in range(nq):
            fq = forces[j, q]
            fr = fr + load_table[li, 0, q] * fq
            ft = ft + load_table[li, 1, q] * fq
            fz = fz + load_table[li, 2, q] * fq
        fac_c = wp.float64(1.0)
        fac_s = wp.float64(0.0)
        if h == wp.float64(0.0):
            fac_c = wp.float64(0.5)
        elif lagrangian != 0:
            ph = h * omega * taus[j]
            fac_c = wp.cos(ph)
            fac_s = -wp.sin(ph)
        r6 = r6 + vec6d(fac_c * fr, fac_c * ft, fac_c * fz, fac_s * fr, fac_s * ft, fac_s * fz)
    if h == wp.float64(0.0):
        r6 = r6 + vec6d(fc0[3 * i], fc0[3 * i + 1], fc0[3 * i + 2], wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    base = 36 * nh * cls[i, k] + k
    vn = matvec6(Av, base, nh, v6) + (dt / m) * matvec6(Af, base, nh, r6)
    un = u6 + dt * vn
    store6(v_out, i, k, vn)
    store6(uh_out, i, k, un)
    if bad6(vn) + bad6(un) > 0:
        flag[0] = 1


@wp.kernel
def step_kernel(j: int, bptr: wp.array(dtype=wp.int32), bcol: wp.array(dtype=wp.int32),
                bval: wp.array(dtype=wp.float64),
                uh_in: wp.array3d(dtype=wp.float64), v_in: wp.array3d(dtype=wp.float64),
                uh_out: wp.array3d(dtype=wp.float64), v_out: wp.array3d(dtype=wp.float64),
                mass: wp.array(dtype=wp.float64), cls: wp.array2d(dtype=wp.int32),
                Av: wp.array(dtype=wp.float64), Af: wp.array(dtype=wp.float64), D6: wp.array(dtype=wp.float64),
                hval: wp.array(dtype=wp.float64), load_index: wp.array(dtype=wp.int32),
                load_table: wp.array3d(dtype=wp.float64), forces: wp.array2d(dtype=wp.float64),
                taus: wp.array(dtype=wp.float64), fc0: wp.array(dtype=wp.float64),
                omega: wp.float64, dt: wp.float64, beta: wp.float64, lagrangian: int, nq: int,
                flag: wp.array(dtype=wp.int32)):
    i, k = wp.tid()
    node_step(i, k, j, bptr, bcol, bval, uh_in, v_in, uh_out, v_out, mass, cls, Av, Af, D6, hval,
              load_index, load_table, forces, taus, fc0, omega, dt, beta, lagrangian, nq, flag)


@wp.kernel
def block_kernel(nsteps: int, n_nodes: int, nh: int, bptr: wp.array(dtype=wp.int32),
                 bcol: wp.array(dtype=wp.int32), bval: wp.array(dtype=wp.float64),
                 uh_a: wp.array3d(dtype=wp.float64), v_a: wp.array3d(dtype=wp.float64),
                 uh_b: wp.array3d(dtype=wp.float64), v_b: wp.array3d(dtype=wp.float64),
                 mass: wp.array(dtype=wp.float64), cls: wp.array2d(dtype=wp.int32),
                 Av: wp.array(dtype=wp.float64), Af: wp.array(dtype=wp.float64), D6: wp.array(dtype=wp.float64),
                 hval: wp.array(dtype=wp.float64), load_index: wp.array(dtype=wp.int32),
                 load_table: wp.array3d(dtype=wp.float64), forces: wp.array2d(dtype=wp.float64),
                 taus: wp.array(dtype=wp.float64), fc0: wp.array(dtype=wp.float64),
                 omega: wp.float64, dt: wp.float64, beta: wp.float64, lagrangian: int, nq: int,
                 flag: wp.array(dtype=wp.int32)):
    """CPU: a whole block of steps in one launch (serial loops; even steps a -> b, odd b -> a)."""
    for s in range(nsteps):
        for i in range(n_nodes):
            for k in range(nh):
                if s % 2 == 0:
                    node_step(i, k, s, bptr, bcol, bval, uh_a, v_a, uh_b, v_b, mass, cls, Av, Af, D6,
                              hval, load_index, load_table, forces, taus, fc0, omega, dt, beta, lagrangian, nq, flag)
                else:
                    node_step(i, k, s, bptr, bcol, bval, uh_b, v_b, uh_a, v_a, mass, cls, Av, Af, D6,
                              hval, load_index, load_table, forces, taus, fc0, omega, dt, beta, lagrangian, nq, flag)


class WarpBackend:
    def __init__(self, tab: StepTables, device: str):
        wp.init()
        if device == "cuda" and not wp.is_cuda_available():
            from .operators import KernelError

            raise KernelError("device: 'cuda' asked for but Warp finds no CUDA device")
        self.device = wp.get_device("cuda:0" if device == "cuda" else "cpu")
        self.tab = tab
        d = self.device
        n, nh = 3 * tab.n_nodes, tab.nh
        self.nq = 2 * tab.n_contacts

        def arr(x, dtype=wp.float64):
            return wp.array(np.ascontiguousarray(x), dtype=dtype, device=d)

        bptr, bcol, bval = node_blocks(tab)
        self.const = dict(
            bptr=arr(bptr, wp.int32), bcol=arr(bcol, wp.int32), bval=arr(bval), mass=arr(tab.mass),
            cls=arr(tab.cls, wp.int32), Av=arr(harmonic_minor(tab.Av)), Af=arr(harmonic_minor(tab.Af)),
            D6=arr(harmonic_minor(tab.D6[None])), hval=arr(tab.harmonics),
            load_index=arr(tab.load_index, wp.int32),
            load_table=arr(tab.load_table.reshape(len(tab.load_table), 3, self.nq)
                           if len(tab.load_table) else np.zeros((1, 3, self.nq))),
        )
        self.fc0 = arr(tab.fc0)
        self.bufs = [[wp.zeros((n, nh, 2), dtype=wp.float64, device=d) for _ in range(2)] for _ in range(2)]
        self.snap = [wp.zeros((n, nh, 2), dtype=wp.float64, device=d) for _ in range(2)]
        self.forces = wp.zeros((BLOCK, self.nq), dtype=wp.float64, device=d)
        self.taus = wp.zeros(BLOCK, dtype=wp.float64, device=d)
        self.flag = wp.zeros(1, dtype=wp.int32, device=d)
        self.cur = 0
        self.graph = None
        self.scalars = (wp.float64(tab.omega), wp.float64(tab.dt), wp.float64(tab.beta), int(tab.lagrangian), self.nq)

    # state: bufs[cur] = (uh, v)
    def set(self, uh, v):
        self.bufs[self.cur][0].assign(uh)
        self.bufs[self.cur][1].assign(v)

    def get(self):
        b = self.bufs[self.cur]
        return b[0].numpy().copy(), b[1].numpy().copy()

    def snapshot(self):
        wp.copy(self.snap[0], self.bufs[self.cur][0])
        wp.copy(self.snap[1], self.bufs[self.cur][1])
        self.flag.zero_()

    def restore(self):
        wp.copy(self.bufs[self.cur][0], self.snap[0])
        wp.copy(self.bufs[self.cur][1], self.snap[1])
        self.flag.zero_()

    def ok(self) -> bool:
        return int(self.flag.numpy()[0]) == 0

    def _step_inputs(self, j, src, dst):
        c = self.const
        return [j, c["bptr"], c["bcol"], c["bval"], src[0], src[1], dst[0], dst[1], c["mass"],
                c["cls"], c["Av"], c["Af"], c["D6"], c["hval"], c["load_index"], c["load_table"], self.forces,
                self.taus, self.fc0, *self.scalars, self.flag]

    def _launch(self, j):
        src, dst = self.bufs[self.cur], self.bufs[1 - self.cur]
        wp.launch(step_kernel, dim=(self.tab.n_nodes, self.tab.nh), inputs=self._step_inputs(j, src, dst),
                  device=self.device)
        self.cur = 1 - self.cur

    def advance(self, forces, taus):
        m, f, t = padded_block(forces, taus, self.nq)
        self.forces.assign(f)
        self.taus.assign(t)
        if self.device.is_cpu:
            self._advance_cpu(m)
        elif m == BLOCK:
            if self.graph is None:
                with wp.ScopedCapture(device=self.device) as cap:
                    for j in range(BLOCK):
                        self._launch(j)
                self.graph = cap.graph  # BLOCK is even: the capture ends on the buffers it started from
            wp.capture_launch(self.graph)
        else:
            for j in range(m):
                self._launch(j)

    def _advance_cpu(self, m):
        a, b = self.bufs[self.cur], self.bufs[1 - self.cur]
        c = self.const
        wp.launch(block_kernel, dim=1, device=self.device,
                  inputs=[m, self.tab.n_nodes, self.tab.nh, c["bptr"], c["bcol"], c["bval"],
                          a[0], a[1], b[0], b[1], c["mass"], c["cls"], c["Av"], c["Af"], c["D6"], c["hval"],
                          c["load_index"], c["load_table"], self.forces, self.taus, self.fc0, *self.scalars,
                          self.flag])
        if m % 2:
            self.cur = 1 - self.cur
