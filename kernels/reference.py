"""NumPy/SciPy reference backend: the step written with whole-array operations (Eqs. 25-26, 34-35).

One SciPy SpMM of each of A, C, S over the (dof, harmonic x cos/sin) state per step, then the per-node
6x6 kick (``operators``): the generic class of each harmonic as one einsum over all nodes, the few
constrained (node, harmonic) pairs (axis, clamps) overwritten with their own matrices.
"""
from __future__ import annotations

import numpy as np

from .integrator import LIMIT, csr_mats, effective_force, energy_sums, from6, to6
from .operators import StepTables


class NumpyBackend:
    launch = None  # how blocks run on a GPU (``Integrator.launch``): never, here

    def __init__(self, tab: StepTables):
        self.tab = tab
        self.mats = csr_mats(tab)
        N, nh = tab.n_nodes, tab.nh
        # the most frequent class of each harmonic is applied to every node, the others overwritten
        self.generic = np.array([np.bincount(tab.cls[:, k]).argmax() for k in range(nh)])
        kk = np.arange(nh)
        self.Av_gen, self.Af_gen = tab.Av[self.generic, kk], tab.Af[self.generic, kk]
        si, sk = np.nonzero(tab.cls != self.generic[None, :])
        self.si, self.sk = si, sk
        self.Av_sp, self.Af_sp = tab.Av[tab.cls[si, sk], sk], tab.Af[tab.cls[si, sk], sk]
        self.loaded = np.flatnonzero(tab.load_index >= 0)
        self.table = tab.load_table.reshape(len(self.loaded), 3, -1)
        self.uh = np.zeros((3 * N, nh, 2))
        self.v = np.zeros_like(self.uh)
        self._snap = None

    def set(self, uh, v):
        self.uh, self.v = uh.copy(), v.copy()

    def get(self):
        return self.uh.copy(), self.v.copy()

    def snapshot(self):
        self._snap = (self.uh.copy(), self.v.copy())

    def restore(self):
        self.uh, self.v = self._snap[0].copy(), self._snap[1].copy()

    def ok(self) -> bool:
        return bool(np.all(np.abs(self.uh) < LIMIT) and np.all(np.abs(self.v) < LIMIT))

    def energy_sums(self):
        return energy_sums(self.tab, self.mats, self.uh, self.v)

    def load_factors(self, tau):
        """(nh, 2) multipliers of the contact force F for harmonic h: Eq. 26 rotating / Eq. 34 fixed frame."""
        h = self.tab.harmonics
        if self.tab.lagrangian:
            fac = np.stack([np.cos(h * self.tab.omega * tau), -np.sin(h * self.tab.omega * tau)], axis=1)
        else:
            fac = np.stack([np.ones_like(h), np.zeros_like(h)], axis=1)
        fac[h == 0] = (0.5, 0.0)
        return fac

    def advance(self, forces, taus):
        tab = self.tab
        N, nh, dt = tab.n_nodes, tab.nh, tab.dt
        for f, tau in zip(forces, taus):
            Fn = np.zeros((N, 3))
            Fn[self.loaded] = self.table @ f.ravel()
            R = Fn.reshape(-1)[:, None, None] * self.load_factors(tau)[None]
            R[:, tab.harmonics == 0, 0] += tab.fc0[:, None]
            R -= effective_force(tab, self.mats, self.uh)
            if tab.beta:
                R -= tab.beta * self._elastic(self.v)
            v6, r6 = to6(self.v, N, nh), to6(R, N, nh)
            vn = np.empty_like(v6)
            for k in range(nh):
                vn[:, k] = v6[:, k] @ self.Av_gen[k].T + (dt / tab.mass)[:, None] * (r6[:, k] @ self.Af_gen[k].T)
            si, sk = self.si, self.sk
            vn[si, sk] = (np.einsum("nab,nb->na", self.Av_sp, v6[si, sk])
                          + (dt / tab.mass[si])[:, None] * np.einsum("nab,nb->na", self.Af_sp, r6[si, sk]))
            self.v = from6(vn, N, nh)
            self.uh = self.uh + dt * self.v

    def _elastic(self, X):
        from .integrator import elastic_force

        return elastic_force(self.tab, self.mats, X)
