"""Taichi backend (arch cpu and cuda), float64: the same per-(node, harmonic) step as the Warp backend.

One kernel launch runs UNROLL steps: its body is UNROLL top-level parallel loops over (node, harmonic)
(unrolled with ti.static), which Taichi runs one after the other with a device-wide barrier between them,
so the parallel loop is never serialised and no Python runs between those steps. The state ping-pongs
between two buffer pairs (even steps a -> b, odd b -> a). Taichi is initialised once per process; asking
for another arch re-initialises it, which invalidates Taichi integrators made before.

Taichi 1.7.4 parallelises only top-level loops (a ti.loop_config(serialize=True) outer time loop would run its
inner loops serially too) and offers no user CUDA-graph capture, so unrolled top-level loops are the way to put
several steps in one launch. Measured here (2-core CPU, 387-dof model, H = 3): UNROLL = 16 took 115 s to
compile, UNROLL = 4 8.8 s (2 300 steps/s), UNROLL = 2 2.9 s (2 420 steps/s); on the H100 UNROLL = 4 gives
6 200-14 000 steps/s on the default wheelset (benchmarks/results/kernels_h100.md).
"""

import numpy as np
import taichi as ti

from .integrator import BLOCK, LIMIT, padded_block
from .operators import StepTables

UNROLL = 4
_ARCH = {"value": None}
f64 = ti.f64
nd1 = ti.types.ndarray(dtype=f64, ndim=1)
nd2 = ti.types.ndarray(dtype=f64, ndim=2)
nd3 = ti.types.ndarray(dtype=f64, ndim=3)
nd4 = ti.types.ndarray(dtype=f64, ndim=4)
ni1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
ni2 = ti.types.ndarray(dtype=ti.i32, ndim=2)


def _init(device: str) -> None:
    if _ARCH["value"] != device:
        ti.init(arch=ti.cuda if device == "cuda" else ti.cpu, default_fp=f64, default_ip=ti.i32,
                log_level=ti.WARN, offline_cache=True)
        _ARCH["value"] = device


@ti.func
def row_force(row, k, h, indptr: ti.template(), indices: ti.template(), va: ti.template(), vc: ti.template(), vs: ti.template(), x: ti.template()):
    kc = ti.cast(0.0, f64)
    ks = ti.cast(0.0, f64)
    for nz in range(indptr[row], indptr[row + 1]):
        j = indices[nz]
        d = va[nz] + h * h * vc[nz]
        hs = h * vs[nz]
        xc = x[j, k, 0]
        xs = x[j, k, 1]
        kc += d * xc + hs * xs
        ks += d * xs - hs * xc
    return ti.Vector([kc, ks], dt=f64)


@ti.func
def matvec6(Mx: ti.template(), c, k, y):
    out = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dt=f64)
    for a in ti.static(range(6)):
        acc = ti.cast(0.0, f64)
        for b in ti.static(range(6)):
            acc += Mx[c, k, a, b] * y[b]
        out[a] = acc
    return out


@ti.func
def node_step(i, k, j, indptr: ti.template(), indices: ti.template(), va: ti.template(), vc: ti.template(), vs: ti.template(), uh_in: ti.template(), v_in: ti.template(), uh_out: ti.template(), v_out: ti.template(), mass: ti.template(), cls: ti.template(), Av: ti.template(), Af: ti.template(), D6: ti.template(), hval: ti.template(), load_index: ti.template(), load_table: ti.template(), forces: ti.template(), taus: ti.template(), fc0: ti.template(), omega, dt, beta, lagrangian, nq, flag: ti.template()):
    h = hval[k]
    e = [row_force(3 * i + q, k, h, indptr, indices, va, vc, vs, uh_in) for q in ti.static(range(3))]
    u6 = ti.Vector([uh_in[3 * i + (q % 3), k, q // 3] for q in ti.static(range(6))], dt=f64)
    v6 = ti.Vector([v_in[3 * i + (q % 3), k, q // 3] for q in ti.static(range(6))], dt=f64)
    m = mass[i]
    d6u = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dt=f64)
    for a in ti.static(range(6)):
        acc = ti.cast(0.0, f64)
        for b in ti.static(range(6)):
            acc += D6[k, a, b] * u6[b]
        d6u[a] = acc
    r6 = -ti.Vector([e[q % 3][q // 3] for q in ti.static(range(6))], dt=f64) - m * d6u
    if beta > 0.0:
        g = [row_force(3 * i + q, k, h, indptr, indices, va, vc, vs, v_in) for q in ti.static(range(3))]
        r6 -= beta * ti.Vector([g[q % 3][q // 3] for q in ti.static(range(6))], dt=f64)
    li = load_index[i]
    if li >= 0:
        fr = ti.cast(0.0, f64)
        ft = ti.cast(0.0, f64)
        fz = ti.cast(0.0, f64)
        for q in range(nq):
            fq = forces[j, q]
            fr += load_table[li, 0, q] * fq
            ft += load_table[li, 1, q] * fq
            fz += load_table[li, 2, q] * fq
        fac_c = ti.cast(1.0, f64)
        fac_s = ti.cast(0.0, f64)
        if h == 0.0:
            fac_c = 0.5
        elif lagrangian != 0:
            ph = h * omega * taus[j]
            fac_c = ti.cos(ph)
            fac_s = -ti.sin(ph)
        r6 += ti.Vector([fac_c * fr, fac_c * ft, fac_c * fz, fac_s * fr, fac_s * ft, fac_s * fz], dt=f64)
    if h == 0.0:
        r6 += ti.Vector([fc0[3 * i], fc0[3 * i + 1], fc0[3 * i + 2], 0.0, 0.0, 0.0], dt=f64)
    c = cls[i, k]
    vn = matvec6(Av, c, k, v6) + (dt / m) * matvec6(Af, c, k, r6)
    un = u6 + dt * vn
    bad = 0
    for q in ti.static(range(6)):
        v_out[3 * i + (q % 3), k, q // 3] = vn[q]
        uh_out[3 * i + (q % 3), k, q // 3] = un[q]
        if not (ti.abs(vn[q]) < LIMIT and ti.abs(un[q]) < LIMIT):
            bad = 1
    if bad:
        flag[0] = 1


def _make_kernel(unroll: int):
    @ti.kernel
    def run(j0: ti.i32, n_nodes: ti.i32, nh: ti.i32, indptr: ni1, indices: ni1, va: nd1, vc: nd1, vs: nd1,
            uh_a: nd3, v_a: nd3, uh_b: nd3, v_b: nd3, mass: nd1, cls: ni2, Av: nd4, Af: nd4, D6: nd3, hval: nd1,
            load_index: ni1, load_table: nd3, forces: nd2, taus: nd1, fc0: nd1, omega: f64, dt: f64, beta: f64,
            lagrangian: ti.i32, nq: ti.i32, flag: ni1):
        for s in ti.static(range(unroll)):
            for i, k in ti.ndrange(n_nodes, nh):  # one top-level parallel loop per step
                if ti.static(s % 2 == 0):
                    node_step(i, k, j0 + s, indptr, indices, va, vc, vs, uh_a, v_a, uh_b, v_b, mass, cls, Av, Af, D6,
                              hval, load_index, load_table, forces, taus, fc0, omega, dt, beta, lagrangian, nq, flag)
                else:
                    node_step(i, k, j0 + s, indptr, indices, va, vc, vs, uh_b, v_b, uh_a, v_a, mass, cls, Av, Af, D6,
                              hval, load_index, load_table, forces, taus, fc0, omega, dt, beta, lagrangian, nq, flag)

    return run


_KERNELS: dict = {}


def _kernel(unroll):
    if unroll not in _KERNELS:
        _KERNELS[unroll] = _make_kernel(unroll)
    return _KERNELS[unroll]


class TaichiBackend:
    def __init__(self, tab: StepTables, device: str):
        _init(device)
        self.tab = tab
        n, nh = 3 * tab.n_nodes, tab.nh
        self.nq = 2 * tab.n_contacts

        def arr(x, dtype=f64):
            x = np.ascontiguousarray(x)
            a = ti.ndarray(dtype=dtype, shape=x.shape)
            a.from_numpy(x)
            return a

        lt = tab.load_table.reshape(len(tab.load_table), 3, self.nq) if len(tab.load_table) else np.zeros((1, 3, self.nq))
        self.const = [arr(tab.indptr, ti.i32), arr(tab.indices, ti.i32), arr(tab.a), arr(tab.c), arr(tab.s)]
        self.rest = [arr(tab.mass), arr(tab.cls, ti.i32), arr(tab.Av), arr(tab.Af), arr(tab.D6), arr(tab.harmonics),
                     arr(tab.load_index, ti.i32), arr(lt)]
        self.fc0 = arr(tab.fc0)
        self.bufs = [[ti.ndarray(dtype=f64, shape=(n, nh, 2)) for _ in range(2)] for _ in range(2)]
        self.snap = [ti.ndarray(dtype=f64, shape=(n, nh, 2)) for _ in range(2)]
        self.forces = ti.ndarray(dtype=f64, shape=(BLOCK, self.nq))
        self.taus = ti.ndarray(dtype=f64, shape=(BLOCK,))
        self.flag = ti.ndarray(dtype=ti.i32, shape=(1,))
        self.cur = 0
        self.scalars = [float(tab.omega), float(tab.dt), float(tab.beta), int(tab.lagrangian), self.nq]

    def set(self, uh, v):
        self.bufs[self.cur][0].from_numpy(np.ascontiguousarray(uh))
        self.bufs[self.cur][1].from_numpy(np.ascontiguousarray(v))

    def get(self):
        b = self.bufs[self.cur]
        return b[0].to_numpy(), b[1].to_numpy()

    def snapshot(self):
        for s, b in zip(self.snap, self.bufs[self.cur]):
            s.copy_from(b)  # device-side copy
        self.flag.fill(0)

    def restore(self):
        for s, b in zip(self.snap, self.bufs[self.cur]):
            b.copy_from(s)
        self.flag.fill(0)

    def ok(self) -> bool:
        return int(self.flag.to_numpy()[0]) == 0

    def _run(self, unroll, j0):
        a, b = self.bufs[self.cur], self.bufs[1 - self.cur]
        _kernel(unroll)(j0, self.tab.n_nodes, self.tab.nh, *self.const, a[0], a[1], b[0], b[1], *self.rest,
                        self.forces, self.taus, self.fc0, *self.scalars, self.flag)
        if unroll % 2:
            self.cur = 1 - self.cur

    def advance(self, forces, taus):
        m, f, t = padded_block(forces, taus, self.nq)
        self.forces.from_numpy(f)
        self.taus.from_numpy(t)
        j = 0
        while m - j >= UNROLL:
            self._run(UNROLL, j)
            j += UNROLL
        while j < m:
            self._run(1, j)
            j += 1
