"""Rerun recording of a transient run, written to an .rrd file without a viewer (rerun-sdk 0.41).

Entities (timeline ``time``, seconds of simulated time; ``step``, the integrator step):
    force/<g>/Qa, force/<g>/Qm      applied vertical force at gauge g's wheel and the measured force (Eq. 45), N
    bridge/<g>/S1, bridge/<g>/S2    the two bridge channels (strain units)
    gauges/<g>/strain               radial strain of the first gauge of channel 1 (material angle 0)
    energy/kinetic, potential, total
    wheelset/surface                the deformed 3-D wheelset surface (Mesh3D), every N output samples
    wheelset/contacts               the contact points and their loads (Arrows3D, 1 mm per kN), fixed in space

The surface is the (r, z) cross-section boundary revolved over ``stations`` angles; the displacement at
each vertex is rebuilt from all harmonics, u(theta) = sum_h U~_h cos(h theta) + U-_h sin(h theta) (r,
theta, z components, Eq. 3) from the rotating-frame amplitudes, magnified by ``scale``, and the vertex
colour is the radial strain eps_rr at the same material point (diverging map, symmetric about 0, the
range growing with the largest |eps_rr| seen so far).

World axes: X along the axle (the model's z), Z up; fixed-frame angle phi = 0 (the contact) points down
(-Z), phi turns with the wheel (right-handed about +X). With ``show_rotation = False`` (the default) the
stations are fixed in space: the view is that of a trackside observer, the load and its deformation
stay under the contact and the material streams through the mesh (vertex at phi shows material angle
theta = phi - Omega t). With ``show_rotation = True`` the stations are material points and the surface
entity carries the rigid rotation Omega t as a transform, so the wheel visibly spins.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

APP_ID = "flexwheel"
TIMELINE = "time"


# ---------------------------------------------------------------------------------------------
# The revolved surface


@dataclass(frozen=True)
class Surface:
    """A revolved cross-section boundary: ``nodes`` (mesh node indices) x ``stations`` angles."""

    nodes: np.ndarray  # (nb,) boundary mesh nodes
    rz: np.ndarray  # (nb, 2) their (r, z)
    normals: np.ndarray  # (nb, 2) outward (n_r, n_z) of the boundary
    angles: np.ndarray  # (ns,) station angles, rad
    triangles: np.ndarray  # (2 * nseg * ns, 3) vertex indices; vertex = station * nb + node
    strain_points: np.ndarray  # (nb, 2) where eps_rr is recovered (axis nodes nudged off r = 0)

    @property
    def n_vertices(self) -> int:
        return len(self.nodes) * len(self.angles)


def boundary_segments(mesh) -> np.ndarray:
    """(nseg, 3) [a, b, c]: boundary segments a -> b of the cross-section (split at mid-edge nodes for T6),
    oriented with their element (opposite corner c) on the left, i.e. counter-clockwise in (r, z); the
    segments on the axis r = 0 (inside the body of revolution) are left out."""
    el = mesh.elements
    sides = [(0, 1, 3), (1, 2, 4), (2, 0, 5)]
    corners = np.vstack([el[:, [a, b]] for a, b, _ in sides])
    opposite = np.concatenate([el[:, 3 - a - b] for a, b, _ in sides])
    mids = np.concatenate([el[:, m] for *_, m in sides]) if mesh.order == 2 else None
    key = np.sort(corners, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    on_boundary = counts[inv.ravel()] == 1
    a, b, c = corners[on_boundary, 0], corners[on_boundary, 1], opposite[on_boundary]
    x = mesh.nodes
    ab, ac = x[b] - x[a], x[c] - x[a]
    cw = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0] < 0  # orient every segment with its element on the left
    a, b = np.where(cw, b, a), np.where(cw, a, b)
    if mids is not None:
        m = mids[on_boundary]
        seg = np.vstack([np.column_stack([a, m, c]), np.column_stack([m, b, c])])
    else:
        seg = np.column_stack([a, b, c])
    r = x[:, 0]
    tol = 1e-12 * np.ptp(x, axis=0).max()
    return seg[~((r[seg[:, 0]] <= tol) & (r[seg[:, 1]] <= tol))]


def revolved_surface(mesh, stations: int, scale_length: float) -> Surface:
    """The boundary of the cross-section revolved over ``stations`` equally spaced angles."""
    seg = boundary_segments(mesh)
    nodes, local = np.unique(seg[:, :2], return_inverse=True)
    local = local.reshape(-1, 2)
    x = mesh.nodes
    d = x[seg[:, 1]] - x[seg[:, 0]]
    n = np.column_stack([d[:, 1], -d[:, 0]])
    inward = np.einsum("ij,ij->i", n, x[seg[:, 2]] - x[seg[:, 0]]) > 0
    n[inward] *= -1
    n /= np.hypot(*n.T)[:, None]
    normals = np.zeros((len(nodes), 2))
    np.add.at(normals, local[:, 0], n)
    np.add.at(normals, local[:, 1], n)
    normals /= np.maximum(np.hypot(*normals.T), 1e-300)[:, None]
    nb = len(nodes)
    k = np.arange(stations)[:, None]
    k1 = (k + 1) % stations
    a, b = local[:, 0][None], local[:, 1][None]
    quads = [k * nb + a, k * nb + b, k1 * nb + b, k1 * nb + a]
    tri = np.concatenate([np.stack([quads[0], quads[1], quads[2]], -1).reshape(-1, 3),
                          np.stack([quads[0], quads[2], quads[3]], -1).reshape(-1, 3)])
    rz = x[nodes]
    pts = rz.copy()
    pts[:, 0] = np.maximum(pts[:, 0], 1e-6 * scale_length)
    return Surface(nodes, rz, normals, 2 * np.pi * np.arange(stations) / stations, tri.astype(np.uint32), pts)


def harmonic_field(amps: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """sum_h a~_h cos(h theta) + a-_h sin(h theta): amps (H+1, 2, ...) at angles theta (ns,) -> (ns, ...)."""
    h = np.arange(amps.shape[0])
    c, s = np.cos(np.outer(theta, h)), np.sin(np.outer(theta, h))
    flat = amps.reshape(amps.shape[0], 2, -1)
    return (c @ flat[:, 0] + s @ flat[:, 1]).reshape((len(theta),) + amps.shape[2:])


def surface_displacement(surface: Surface, P: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(ns, nb, 3) displacement (u_r, u_theta, u_z) of the surface nodes at material angles theta (Eq. 3)."""
    dofs = 3 * surface.nodes[:, None] + np.arange(3)
    return harmonic_field(P[:, :, dofs], theta)


def surface_radial_strain(Ea_rr, Eb_rr, P: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(ns, nb) eps_rr at material angles theta: eps~_h = Ea P~ + h Eb P-, eps-_h = Ea P- - h Eb P~."""
    h = np.arange(P.shape[0])[:, None]
    a = np.stack([(Ea_rr @ P[:, 0].T).T, (Ea_rr @ P[:, 1].T).T], 1)  # (H+1, 2, nb)
    b = np.stack([(Eb_rr @ P[:, 0].T).T, (Eb_rr @ P[:, 1].T).T], 1)
    eps = np.stack([a[:, 0] + h * b[:, 1], a[:, 1] - h * b[:, 0]], 1)
    eps[0, 1] = 0.0
    return harmonic_field(eps, theta)


def world_positions(surface: Surface, u: np.ndarray, phi: np.ndarray, scale: float) -> np.ndarray:
    """(ns * nb, 3) world X (axle), Y, Z of the deformed vertices placed at angles phi (ns,)."""
    r = surface.rz[None, :, 0] + scale * u[..., 0]
    ut = scale * u[..., 1]
    z = surface.rz[None, :, 1] + scale * u[..., 2]
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    # e_r = (0, sin phi, -cos phi), e_theta = (0, cos phi, sin phi)
    return np.stack([z, r * s + ut * c, -r * c + ut * s], -1).reshape(-1, 3)


def world_normals(surface: Surface, phi: np.ndarray) -> np.ndarray:
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    nr, nz = surface.normals[None, :, 0], surface.normals[None, :, 1]
    return np.stack([np.broadcast_to(nz, (len(phi), len(surface.nodes))), nr * s, -nr * c], -1).reshape(-1, 3)


def diverging_colours(values: np.ndarray, limit: float) -> np.ndarray:
    """RGB uint8 of values in [-limit, limit] on matplotlib's 'coolwarm' map."""
    from matplotlib import colormaps

    x = 0.5 + 0.5 * np.clip(values / (limit if limit > 0 else 1.0), -1.0, 1.0)
    return (colormaps["coolwarm"](x.ravel())[:, :3] * 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------------
# The recording


def blueprint():
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/wheelset", name="deformed wheelset"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/force", name="Qa and Qm (N)"),
                rrb.TimeSeriesView(origin="/bridge", name="bridge channels"),
                rrb.TimeSeriesView(origin="/gauges", name="gauge radial strain"),
                rrb.TimeSeriesView(origin="/energy", name="energy (J)"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class RerunLog:
    """Streams the run's signals and deformed meshes to an .rrd file."""

    def __init__(self, path, model, omega: float, gauge_ids, stations: int = 72, scale: float = 300.0,
                 show_rotation: bool = False, recording_id: str | None = None):
        import rerun as rr

        self.rr = rr
        self.path = Path(path)
        self.model = model
        self.omega = float(omega)
        self.gauge_ids = list(gauge_ids)
        self.scale = float(scale)
        self.show_rotation = bool(show_rotation)
        self.rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
        self.rec.save(str(self.path), default_blueprint=blueprint())
        self.surface = revolved_surface(model.mesh, stations, model.geometry.scale)
        Ea, Eb = model.strain_operator(self.surface.strain_points)
        self.Ea_rr, self.Eb_rr = Ea[0::6].tocsr(), Eb[0::6].tocsr()
        self.strain_limit = 0.0
        self.n_frames = 0
        self.closed = False
        self._log_static()

    def _log_static(self):
        rr, rec = self.rr, self.rec
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        phi = self.surface.angles
        rec.log("wheelset/surface", rr.Mesh3D.from_fields(triangle_indices=self.surface.triangles,
                                                          vertex_normals=world_normals(self.surface, phi)), static=True)
        for g in self.gauge_ids:
            rec.log(f"force/{g}/Qa", rr.SeriesLines(names=f"Qa (wheel of gauge {g})", widths=1.5), static=True)
            rec.log(f"force/{g}/Qm", rr.SeriesLines(names=f"Qm (gauge {g})", widths=1.5), static=True)
            rec.log(f"bridge/{g}/S1", rr.SeriesLines(names=f"S1 (gauge {g})"), static=True)
            rec.log(f"bridge/{g}/S2", rr.SeriesLines(names=f"S2 (gauge {g})"), static=True)
            rec.log(f"gauges/{g}/strain", rr.SeriesLines(names=f"eps_rr (gauge {g}, angle 0)"), static=True)

    def signals(self, time, step, Qa, Qm, S1, S2, strain, energy: dict):
        """One block of output samples: time (n,), step (n,), Qa/Qm/S1/S2/strain (n, n_gauges)."""
        rr, rec = self.rr, self.rec
        idx = [rr.TimeColumn(TIMELINE, duration=np.asarray(time, float)), rr.TimeColumn("step", sequence=np.asarray(step))]
        for j, g in enumerate(self.gauge_ids):
            for path, vals in ((f"force/{g}/Qa", Qa), (f"force/{g}/Qm", Qm), (f"bridge/{g}/S1", S1),
                               (f"bridge/{g}/S2", S2), (f"gauges/{g}/strain", strain)):
                rec.send_columns(path, indexes=idx, columns=rr.Scalars.columns(scalars=np.asarray(vals[:, j], float)))
        for k, v in energy.items():
            rec.send_columns(f"energy/{k}", indexes=idx, columns=rr.Scalars.columns(scalars=np.asarray(v, float)))

    def mesh(self, t: float, step: int, P: np.ndarray, forces: np.ndarray | None = None):
        """One deformed-surface frame from the rotating-frame amplitudes P (H+1, 2, 3N) at time t."""
        rr, rec = self.rr, self.rec
        rec.set_time(TIMELINE, duration=float(t))
        rec.set_time("step", sequence=int(step))
        stations = self.surface.angles
        theta = stations if self.show_rotation else stations - self.omega * t
        u = surface_displacement(self.surface, P, theta)
        eps = surface_radial_strain(self.Ea_rr, self.Eb_rr, P, theta)
        self.strain_limit = max(self.strain_limit, float(np.abs(eps).max()))
        pos = world_positions(self.surface, u, stations, self.scale).astype(np.float32)
        rec.log("wheelset/surface", rr.Mesh3D.from_fields(vertex_positions=pos,
                                                          vertex_colors=diverging_colours(eps, self.strain_limit)))
        if self.show_rotation:
            rec.log("wheelset/surface", rr.Transform3D(rotation=rr.RotationAxisAngle(axis=[1.0, 0.0, 0.0],
                                                                             angle=rr.Angle(rad=self.omega * t))))
        if forces is not None:
            self._contacts(forces)
        self.n_frames += 1

    def _contacts(self, forces):
        """Arrows at the contact points (fixed in space) along the force on the wheel, 1 mm per kN."""
        rr = self.rr
        cp = self.model.geometry.contacts
        origin = np.column_stack([cp[:, 1], np.zeros(len(cp)), -cp[:, 0]])  # phi = 0: e_r = -Z
        # f = (-Q, 0, Y) in (r, theta, z) = -Q e_r + Y e_X, drawn ending at the contact point
        vec = 1e-6 * np.column_stack([forces[:, 1], np.zeros(len(cp)), forces[:, 0]])
        self.rec.log("wheelset/contacts", rr.Arrows3D(origins=origin - vec, vectors=vec, colors=[40, 40, 40]))

    def close(self):
        if not self.closed:
            self.rec.flush()
            self.rec.disconnect()
            self.closed = True
