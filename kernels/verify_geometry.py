"""A small wheelset for the time-domain verification: coarse, with no short edges, so dt_critical is large.

An axle (r <= 0.09 m, journals clamped) carrying two straight disc wheels of radius 0.43 m, 50 mm thick
webs and a rim; contacts on the treads, radial-strain gauges on the webs. Only the discretisation is
small: every term of Eqs. (25)-(35) is present, and the check compares two solutions of the same system.
"""
from __future__ import annotations

from flexwheel.model.geometry import geometry_from_dict


def wheel(sign: float) -> list:
    pts = [[0.09, 0.60], [0.16, 0.60], [0.16, 0.68], [0.36, 0.68], [0.36, 0.62], [0.43, 0.62],
           [0.43, 0.78], [0.36, 0.78], [0.36, 0.73], [0.16, 0.73], [0.16, 0.80], [0.09, 0.80]]
    out = [[r, sign * z] for r, z in pts]
    return out if sign > 0 else out[::-1]


def verification_geometry(size: float = 0.06, order: int = 2):
    d = {
        "name": "verification-wheelset",
        "rolling_radius": 0.43,
        "material": {"E": 2.1e11, "nu": 0.3, "rho": 7850.0},
        "mesh": {"size": size, "order": order},
        "region": [{"polygon": [[0.0, -1.0], [0.09, -1.0], [0.09, 1.0], [0.0, 1.0]]},
                   {"polygon": wheel(1.0)}, {"polygon": wheel(-1.0)}],
        "constraint": [{"segment": [[0.09, 0.92], [0.09, 1.0]], "dofs": ["r", "theta", "z"]},
                       {"segment": [[0.09, -0.92], [0.09, -1.0]], "dofs": ["r", "theta", "z"]}],
        "contact": [{"point": [0.43, 0.70]}, {"point": [0.43, -0.70]}],
        "gauge": [{"point": [0.26, 0.705]}, {"point": [0.26, -0.705]}],
    }
    return geometry_from_dict(d)
