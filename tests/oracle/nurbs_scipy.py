#!/usr/bin/env python3
"""Independent values of B-spline and NURBS surfaces and their derivatives,
for the unit tests of src/solver/surface/nurbs (which read the fixture, so
`cargo test` needs no scipy).

The evaluator is scipy's: FITPACK's `bisplev` (with dx, dy for the
derivatives) on each coordinate, cross-checked against a tensor product of
`scipy.interpolate.BSpline` basis functions. A rational patch is evaluated on
its homogeneous coordinates (w x, w y, w z, w) and divided here as
x = A · (1/w), with the derivatives of 1/w and the product rule.

    python3 tests/oracle/nurbs_scipy.py > tests/fixtures/nurbs_scipy.json

Needs numpy and scipy (e.g. in a virtual environment:
`python3 -m venv venv && venv/bin/pip install numpy scipy`).
"""

import json
import sys

import numpy as np
from scipy.interpolate import BSpline, bisplev

# (dx, dy) of the jet's entries, in the order of the fixture
ORDERS = {"x": (0, 0), "xu": (1, 0), "xv": (0, 1), "xuu": (2, 0), "xuv": (1, 1), "xvv": (0, 2)}


def fitpack(coeffs, knots_u, knots_v, p, q, u, v, dx, dy):
    """∂^dx_u ∂^dy_v of the scalar spline with coefficient matrix `coeffs`."""
    tck = [np.asarray(knots_u), np.asarray(knots_v), coeffs.ravel(), p, q]
    return float(bisplev(u, v, tck, dx=dx, dy=dy))


def tensor(coeffs, knots_u, knots_v, p, q, u, v, dx, dy):
    """The same by BSpline basis functions: N_u^(dx)(u)ᵀ C N_v^(dy)(v)."""
    nu, nv = coeffs.shape
    bu = BSpline(np.asarray(knots_u), np.eye(nu), p)(u, nu=dx)
    bv = BSpline(np.asarray(knots_v), np.eye(nv), q)(v, nu=dy)
    return float(bu @ coeffs @ bv)


def derivatives(coeffs, knots_u, knots_v, p, q, u, v):
    """Every (dx, dy) of ORDERS for one scalar spline, the two evaluators agreeing."""
    out = {}
    for name, (dx, dy) in ORDERS.items():
        a = fitpack(coeffs, knots_u, knots_v, p, q, u, v, dx, dy)
        b = tensor(coeffs, knots_u, knots_v, p, q, u, v, dx, dy)
        assert abs(a - b) <= 1e-11 * max(1.0, abs(a)), (name, u, v, a, b)
        out[name] = a
    return out


def jet(points, weights, knots_u, knots_v, p, q, u, v):
    """x, x_u, x_v, x_uu, x_uv, x_vv of the patch at (u, v)."""
    w = np.ones(points.shape[:2]) if weights is None else weights
    homogeneous = [derivatives(points[:, :, c] * w, knots_u, knots_v, p, q, u, v) for c in range(3)]
    if weights is None:
        return {name: [homogeneous[c][name] for c in range(3)] for name in ORDERS}
    d = derivatives(w, knots_u, knots_v, p, q, u, v)
    # r = 1/w and its derivatives
    r = 1.0 / d["x"]
    r_u = -d["xu"] * r * r
    r_v = -d["xv"] * r * r
    r_uu = 2.0 * d["xu"] ** 2 * r**3 - d["xuu"] * r * r
    r_vv = 2.0 * d["xv"] ** 2 * r**3 - d["xvv"] * r * r
    r_uv = 2.0 * d["xu"] * d["xv"] * r**3 - d["xuv"] * r * r
    out = {name: [] for name in ORDERS}
    for a in homogeneous:
        out["x"].append(a["x"] * r)
        out["xu"].append(a["xu"] * r + a["x"] * r_u)
        out["xv"].append(a["xv"] * r + a["x"] * r_v)
        out["xuu"].append(a["xuu"] * r + 2.0 * a["xu"] * r_u + a["x"] * r_uu)
        out["xvv"].append(a["xvv"] * r + 2.0 * a["xv"] * r_v + a["x"] * r_vv)
        out["xuv"].append(a["xuv"] * r + a["xu"] * r_v + a["xv"] * r_u + a["x"] * r_uv)
    return out


def case(name, spec, points_uv):
    p, q = spec["degree"]
    net = np.array(spec["control_points"], dtype=float)
    weights = np.array(spec["weights"], dtype=float) if "weights" in spec else None
    jets = [jet(net, weights, spec["knots_u"], spec["knots_v"], p, q, u, v) for u, v in points_uv]
    return {"name": name, "surface": spec, "points": points_uv, "jets": jets}


def main():
    rng = np.random.default_rng(35)
    # FITPACK differentiates below the degree only: second derivatives need
    # degree 3 or more
    p, q = 4, 3
    # clamped, non-uniform, a double interior knot (C² there)
    knots_u = [0.0] * 5 + [0.7, 1.3, 1.3] + [2.0] * 5
    # unclamped: the domain [knots_v[3], knots_v[6]] = [0, 1.5]
    knots_v = [-1.2, -0.7, -0.4, 0.0, 0.5, 1.1, 1.5, 2.2, 2.6, 3.0]
    nu, nv = len(knots_u) - p - 1, len(knots_v) - q - 1
    # a wavy sheet over its Greville abscissae: regular everywhere
    gu = [sum(knots_u[i + 1 : i + p + 1]) / p for i in range(nu)]
    gv = [sum(knots_v[j + 1 : j + q + 1]) / q for j in range(nv)]
    net = [
        [
            [
                gu[i] + 0.05 * rng.standard_normal(),
                gv[j] + 0.05 * rng.standard_normal(),
                0.4 * rng.standard_normal(),
            ]
            for j in range(nv)
        ]
        for i in range(nu)
    ]
    weights = [[float(rng.uniform(0.5, 2.0)) for _ in range(nv)] for _ in range(nu)]
    # random points, the corners, and points on interior knots (C² there:
    # no knot is repeated more than p − 2 times)
    points = [[float(rng.uniform(0.0, 2.0)), float(rng.uniform(0.0, 1.5))] for _ in range(60)]
    points += [[0.0, 0.0], [2.0, 0.0], [0.0, 1.5], [2.0, 1.5], [0.7, 0.5], [1.3, 1.1], [1.3, 0.25]]
    bspline = {
        "kind": "nurbs",
        "degree": [p, q],
        "knots_u": knots_u,
        "knots_v": knots_v,
        "control_points": [[[float(c) for c in x] for x in row] for row in net],
    }
    rational = dict(bspline, weights=weights)
    fixture = {
        "generator": "tests/oracle/nurbs_scipy.py (scipy.interpolate.bisplev, BSpline)",
        "cases": [case("bspline", bspline, points), case("rational", rational, points)],
    }
    json.dump(fixture, sys.stdout, separators=(",", ":"))
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
