#!/usr/bin/env python3
"""The corkscrew x(u, v) = (cos v cos u, cos v sin u, sin v + u) as a bicubic
B-spline surface: scipy's interpolating RectBivariateSpline (s = 0) of each
coordinate on a 41 × 21 grid of [0, 2π] × [−π/2, π/2]. The three fits share
their knots (they depend on the grid only), so their coefficients are one
control net. Writes the surface as beltrami reads it (`{"kind": "nurbs"}`):

    python3 api/examples/corkscrew-bspline.py > api/examples/corkscrew-bspline.json
    beltrami adapt --surface @api/examples/corkscrew-bspline.json \
        --generate structured:101x51 --lambda2 0.002 --boundary sliding \
        --stop iterations --max-iterations 400 -o adapted.json

Needs numpy and scipy.
"""

import json
import sys

import numpy as np
from scipy.interpolate import RectBivariateSpline

GRID = (41, 21)
DEGREE = 3


def main():
    u = np.linspace(0.0, 2.0 * np.pi, GRID[0])
    v = np.linspace(-np.pi / 2.0, np.pi / 2.0, GRID[1])
    uu, vv = np.meshgrid(u, v, indexing="ij")
    coordinates = [np.cos(vv) * np.cos(uu), np.cos(vv) * np.sin(uu), np.sin(vv) + uu]
    fits = [RectBivariateSpline(u, v, c, kx=DEGREE, ky=DEGREE, s=0) for c in coordinates]
    tx, ty = fits[0].tck[:2]
    for f in fits[1:]:
        assert np.array_equal(f.tck[0], tx) and np.array_equal(f.tck[1], ty), "knots differ"
    nu, nv = len(tx) - DEGREE - 1, len(ty) - DEGREE - 1
    net = np.stack([f.tck[2].reshape(nu, nv) for f in fits], axis=-1)
    # the fits interpolate: the grid's values come back
    for f, c in zip(fits, coordinates):
        assert np.max(np.abs(f(u, v) - c)) < 1e-12
    rows = [json.dumps([[float(x) for x in p] for p in row]) for row in net]
    sys.stdout.write(
        '{"kind": "nurbs", "degree": [%d, %d],\n "knots_u": %s,\n "knots_v": %s,\n'
        ' "control_points": [\n  %s\n ]}\n'
        % (
            DEGREE,
            DEGREE,
            json.dumps([float(t) for t in tx]),
            json.dumps([float(t) for t in ty]),
            ",\n  ".join(rows),
        )
    )


if __name__ == "__main__":
    main()
