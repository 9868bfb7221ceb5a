"""Warp backend (devices 'cpu' and 'cuda'): one kernel thread per (node, harmonic), float64.

A thread gathers its node's three CSR rows of A, C, S once for its harmonic (``row_force``: the
(A + h^2 C) and h S terms of K_h on the cos/sin pair), adds the lumped per-node terms, and applies the
implicit-midpoint kick and the drift (``operators``): v' = Av v + dt/m Af R, u_{n+3/2} = u_{n+1/2} + dt v'.
The state (u_{n+1/2}, v_n) ping-pongs between two buffer pairs, so one launch is one step. On CUDA a block
of steps is captured once into a graph (wp.ScopedCapture) and replayed; on the CPU one launch of a serial
kernel runs the whole block (Warp runs CPU kernel threads serially anyway). Every thread flags a
non-finite or overflowing value, so the per-block check reads one int.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from .integrator import BLOCK, LIMIT
from .operators import StepTables

wp.config.quiet = True
vec6d = wp.types.vector(length=6, dtype=wp.float64)
WLIMIT = wp.constant(wp.float64(LIMIT))


@wp.func
def row_force(row: int, k: int, h: wp.float64, indptr: wp.array(dtype=wp.int32), indices: wp.array(dtype=wp.int32),
              va: wp.array(dtype=wp.float64), vc: wp.array(dtype=wp.float64), vs: wp.array(dtype=wp.float64),
              x: wp.array3d(dtype=wp.float64)):
    kc = wp.float64(0.0)
    ks = wp.float64(0.0)
    for nz in range(indptr[row], indptr[row + 1]):
        j = indices[nz]
        d = va[nz] + h * h * vc[nz]
        hs = h * vs[nz]
        xc = x[j, k, 0]
        xs = x[j, k, 1]
        kc = kc + d * xc + hs * xs
        ks = ks + d * xs - hs * xc
    return wp.vec2d(kc, ks)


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
def row6(M: wp.array(dtype=wp.float64), base: int, y: vec6d):
    return (M[base] * y[0] + M[base + 1] * y[1] + M[base + 2] * y[2] + M[base + 3] * y[3] + M[base + 4] * y[4]
            + M[base + 5] * y[5])


@wp.func
def matvec6(M: wp.array(dtype=wp.float64), base: int, y: vec6d):
    """(6x6 row-major block of M at base) @ y, element by element (no 6x6 matrix copied into registers)."""
    return vec6d(row6(M, base, y), row6(M, base + 6, y), row6(M, base + 12, y), row6(M, base + 18, y),
                 row6(M, base + 24, y), row6(M, base + 30, y))


@wp.func
def bad6(y: vec6d):
    b = int(0)
    for q in range(6):
        if not (wp.abs(y[q]) < WLIMIT):
            b = 1
    return b


@wp.func
def node_step(i: int, k: int, j: int,
              indptr: wp.array(dtype=wp.int32), indices: wp.array(dtype=wp.int32),
              va: wp.array(dtype=wp.float64), vc: wp.array(dtype=wp.float64), vs: wp.array(dtype=wp.float64),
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
    e0 = row_force(3 * i, k, h, indptr, indices, va, vc, vs, uh_in)
    e1 = row_force(3 * i + 1, k, h, indptr, indices, va, vc, vs, uh_in)
    e2 = row_force(3 * i + 2, k, h, indptr, indices, va, vc, vs, uh_in)
    u6 = node6(uh_in, i, k)
    v6 = node6(v_in, i, k)
    m = mass[i]
    r6 = -vec6d(e0[0], e1[0], e2[0], e0[1], e1[1], e2[1]) - m * matvec6(D6, 36 * k, u6)
    if beta > wp.float64(0.0):
        g0 = row_force(3 * i, k, h, indptr, indices, va, vc, vs, v_in)
        g1 = row_force(3 * i + 1, k, h, indptr, indices, va, vc, vs, v_in)
        g2 = row_force(3 * i + 2, k, h, indptr, indices, va, vc, vs, v_in)
        r6 = r6 - beta * vec6d(g0[0], g1[0], g2[0], g0[1], g1[1], g2[1])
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
    base = 36 * (cls[i, k] * hval.shape[0] + k)
    vn = matvec6(Av, base, v6) + (dt / m) * matvec6(Af, base, r6)
    un = u6 + dt * vn
    store6(v_out, i, k, vn)
    store6(uh_out, i, k, un)
    if bad6(vn) + bad6(un) > 0:
        flag[0] = 1


@wp.kernel
def step_kernel(j: int, indptr: wp.array(dtype=wp.int32), indices: wp.array(dtype=wp.int32),
                va: wp.array(dtype=wp.float64), vc: wp.array(dtype=wp.float64), vs: wp.array(dtype=wp.float64),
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
    node_step(i, k, j, indptr, indices, va, vc, vs, uh_in, v_in, uh_out, v_out, mass, cls, Av, Af, D6, hval,
              load_index, load_table, forces, taus, fc0, omega, dt, beta, lagrangian, nq, flag)


@wp.kernel
def block_kernel(nsteps: int, n_nodes: int, nh: int, indptr: wp.array(dtype=wp.int32),
                 indices: wp.array(dtype=wp.int32),
                 va: wp.array(dtype=wp.float64), vc: wp.array(dtype=wp.float64), vs: wp.array(dtype=wp.float64),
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
                    node_step(i, k, s, indptr, indices, va, vc, vs, uh_a, v_a, uh_b, v_b, mass, cls, Av, Af, D6,
                              hval, load_index, load_table, forces, taus, fc0, omega, dt, beta, lagrangian, nq, flag)
                else:
                    node_step(i, k, s, indptr, indices, va, vc, vs, uh_b, v_b, uh_a, v_a, mass, cls, Av, Af, D6,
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

        self.const = dict(
            indptr=arr(tab.indptr, wp.int32), indices=arr(tab.indices, wp.int32), va=arr(tab.a), vc=arr(tab.c),
            vs=arr(tab.s), mass=arr(tab.mass), cls=arr(tab.cls, wp.int32), Av=arr(tab.Av.ravel()),
            Af=arr(tab.Af.ravel()), D6=arr(tab.D6.ravel()), hval=arr(tab.harmonics),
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
        return [j, c["indptr"], c["indices"], c["va"], c["vc"], c["vs"], src[0], src[1], dst[0], dst[1], c["mass"],
                c["cls"], c["Av"], c["Af"], c["D6"], c["hval"], c["load_index"], c["load_table"], self.forces,
                self.taus, self.fc0, *self.scalars, self.flag]

    def _launch(self, j):
        src, dst = self.bufs[self.cur], self.bufs[1 - self.cur]
        wp.launch(step_kernel, dim=(self.tab.n_nodes, self.tab.nh), inputs=self._step_inputs(j, src, dst),
                  device=self.device)
        self.cur = 1 - self.cur

    def advance(self, forces, taus):
        m = len(taus)
        f = np.zeros((BLOCK, self.nq))
        f[:m] = forces.reshape(m, self.nq)
        t = np.zeros(BLOCK)
        t[:m] = taus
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
                  inputs=[m, self.tab.n_nodes, self.tab.nh, c["indptr"], c["indices"], c["va"], c["vc"], c["vs"],
                          a[0], a[1], b[0], b[1], c["mass"], c["cls"], c["Av"], c["Af"], c["D6"], c["hval"],
                          c["load_index"], c["load_table"], self.forces, self.taus, self.fc0, *self.scalars,
                          self.flag])
        if m % 2:
            self.cur = 1 - self.cur
