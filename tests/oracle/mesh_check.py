#!/usr/bin/env python3
"""The test suite's own oracle for meshes in the JSON mesh format.

The integration tests (tests/cli.rs) judge what the `beltrami` binary writes
with this script, a second computation written apart from the Rust crate and
sharing no code with it: the surfaces' formulas (from the paper), the corner
angles, the fold and domain checks and the test grids are all its own.
Python standard library only; it never trusts a mesh's own "xyz".

Usage (every command prints one JSON document on stdout):

  mesh_check.py stats SURFACE MESH.json [--initial INITIAL.json]
      The quality of MESH on SURFACE: mean_deviation_deg, std_deviation_deg
      (population), min_angle_deg, max_angle_deg over every non-degenerate
      corner; folded_cells, degenerate_corners, nodes_outside_domain;
      max_xyz_error when the mesh carries "xyz". With --initial (the mesh the
      run started from): topology_changed, and boundary_nodes_left_boundary,
      the nodes that started on a domain edge and are no longer on it.
  mesh_check.py grid SURFACE NU NV
      The uniform NU x NV grid of quads over the surface's domain.
  mesh_check.py trigrid SURFACE NU NV
      The same grid, each quad split along its (i+1, j)-(i, j+1) diagonal.
  mesh_check.py jitter SURFACE NU NV AMPLITUDE SEED
      The quad grid with every interior node moved to a random point of the
      ellipse of semi-axes AMPLITUDE x the grid's steps around it.
  mesh_check.py surfaces
      The surfaces this oracle knows, with their domains.

Definitions:
  - deviation of a corner: |theta - 90| degrees for a quad, |theta - 60| for a
    triangle, theta the angle between the straight 3-D edges x(next) - x(p)
    and x(previous) - x(p) at corner p (the paper's Tables 1 and 2); a corner
    with a zero-length 3-D edge is degenerate and left out.
  - folded cell: a cell with a corner where its two (u, v) edges do not turn
    counter-clockwise (cross product <= 0).
  - on / outside the domain: within 1e-9 x max(1, width, height) of an edge,
    or beyond an edge by more than that.
  - grid nodes: node i * NV + j at (u_i, v_j), u_i = u0 + (i / (NU - 1)) (u1 - u0)
    with u_{NU-1} = u1 exactly (likewise v); quad (i, j) has the corners
    (i, j), (i+1, j), (i+1, j+1), (i, j+1), counter-clockwise.

Mesh format: {"uv": [[u, v], ...], "cells": [[a, b, c] | [a, b, c, d], ...],
"xyz": [[x, y, z], ...] (optional)}.
"""

import json
import math
import random
import sys

TAU = 2.0 * math.pi


def plane(u, v):
    return (u, v, 0.0)


def monkey_saddle(u, v):
    # z = x^3 - 3 x^2 y, as printed in the paper
    return (u, v, u * u * (u - 3.0 * v))


def table(u, v):
    # z = a tanh(80 (1/16 - (x - 1/2)^2 - (y - 1/2)^2)), a = 1/2
    r2 = (u - 0.5) ** 2 + (v - 0.5) ** 2
    return (u, v, 0.5 * math.tanh(80.0 * (0.0625 - r2)))


def corrugated(u, v):
    radius = 4.0 + 0.5 * math.sin(3.0 * v)
    return (radius * math.cos(u), radius * math.sin(u), v)


def corkscrew(u, v):
    c = math.cos(v)
    return (c * math.cos(u), c * math.sin(u), math.sin(v) + u)


# name: (x(u, v), (u0, u1, v0, v1))
SURFACES = {
    "plane": (plane, (0.0, 1.0, 0.0, 1.0)),
    "monkey_saddle": (monkey_saddle, (-1.0, 1.0, -1.0, 1.0)),
    "table": (table, (0.0, 1.0, 0.0, 1.0)),
    "corrugated": (corrugated, (0.0, TAU, 0.0, TAU)),
    "corkscrew": (corkscrew, (0.0, TAU, -0.5 * math.pi, 0.5 * math.pi)),
}


def fail(message):
    sys.stderr.write(f"mesh_check.py: {message}\n")
    sys.exit(2)


def surface(name):
    if name not in SURFACES:
        fail(f"unknown surface {name!r} (known: {', '.join(SURFACES)})")
    return SURFACES[name]


def edge_tolerance(domain):
    u0, u1, v0, v1 = domain
    return 1e-9 * max(1.0, u1 - u0, v1 - v0)


def edges_at(point, domain):
    """The domain edges a (u, v) point lies on: a subset of {u0, u1, v0, v1}."""
    u0, u1, v0, v1 = domain
    tol = edge_tolerance(domain)
    u, v = point
    on = set()
    for name, coordinate, edge in (("u0", u, u0), ("u1", u, u1), ("v0", v, v0), ("v1", v, v1)):
        if abs(coordinate - edge) <= tol:
            on.add(name)
    return on


def outside(point, domain):
    u0, u1, v0, v1 = domain
    tol = edge_tolerance(domain)
    u, v = point
    return not (u0 - tol <= u <= u1 + tol and v0 - tol <= v <= v1 + tol)


def difference(a, b):
    return [a[k] - b[k] for k in range(len(a))]


def angle_deg(e1, e2):
    """The angle between two 3-D vectors, from atan2(|e1 x e2|, e1 . e2)."""
    cross = (
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    )
    sine = math.sqrt(math.fsum(c * c for c in cross))
    cosine = math.fsum(e1[k] * e2[k] for k in range(3))
    return math.degrees(math.atan2(sine, cosine))


def turns_left(p, q, r):
    """Whether the (u, v) edges p -> q and p -> r turn counter-clockwise."""
    a, b = difference(q, p), difference(r, p)
    return a[0] * b[1] - a[1] * b[0] > 0.0


def check_cells(mesh):
    nodes = len(mesh["uv"])
    for k, cell in enumerate(mesh["cells"]):
        if len(cell) not in (3, 4):
            fail(f"cell {k} has {len(cell)} nodes")
        for n in cell:
            if not isinstance(n, int) or not 0 <= n < nodes:
                fail(f"cell {k} names node {n!r}, not one of the {nodes} nodes")


def stats(name, mesh, initial=None):
    x, domain = surface(name)
    check_cells(mesh)
    uv = [(float(p[0]), float(p[1])) for p in mesh["uv"]]
    xyz = [x(u, v) for u, v in uv]
    deviations, angles, folded, degenerate = [], [], 0, 0
    for cell in mesh["cells"]:
        n = len(cell)
        ideal = 90.0 if n == 4 else 60.0
        cell_folded = False
        for k in range(n):
            p, nxt, prev = cell[k], cell[(k + 1) % n], cell[(k + n - 1) % n]
            if not turns_left(uv[p], uv[nxt], uv[prev]):
                cell_folded = True
            e1, e2 = difference(xyz[nxt], xyz[p]), difference(xyz[prev], xyz[p])
            if not any(e1) or not any(e2):
                degenerate += 1
                continue
            theta = angle_deg(e1, e2)
            angles.append(theta)
            deviations.append(abs(theta - ideal))
        folded += cell_folded
    if not deviations:
        fail("the mesh has no corner with two edges of non-zero length")
    mean = math.fsum(deviations) / len(deviations)
    std = math.sqrt(math.fsum((d - mean) ** 2 for d in deviations) / len(deviations))
    out = {
        "surface": name,
        "nodes": len(uv),
        "cells": len(mesh["cells"]),
        "mean_deviation_deg": mean,
        "std_deviation_deg": std,
        "min_angle_deg": min(angles),
        "max_angle_deg": max(angles),
        "folded_cells": folded,
        "degenerate_corners": degenerate,
        "nodes_outside_domain": sum(1 for p in uv if outside(p, domain)),
    }
    if mesh.get("xyz"):
        if len(mesh["xyz"]) != len(uv):
            fail(f"{len(mesh['xyz'])} xyz positions for {len(uv)} nodes")
        out["max_xyz_error"] = max(math.dist(a, b) for a, b in zip(mesh["xyz"], xyz))
    if initial is not None:
        start = [(float(p[0]), float(p[1])) for p in initial["uv"]]
        same = len(start) == len(uv) and initial["cells"] == mesh["cells"]
        out["topology_changed"] = not same
        if same:
            out["boundary_nodes_left_boundary"] = sum(
                1 for a, b in zip(start, uv) if not edges_at(a, domain) <= edges_at(b, domain)
            )
    return out


def ticks(a, b, count):
    """count coordinates from a to b, evenly spaced, the last exactly b."""
    return [a + (i / (count - 1)) * (b - a) if i < count - 1 else b for i in range(count)]


def grid(name, nu, nv, split=False, amplitude=0.0, seed=0):
    if nu < 2 or nv < 2:
        fail(f"a grid needs at least 2 x 2 nodes, not {nu} x {nv}")
    _, (u0, u1, v0, v1) = surface(name)
    us, vs = ticks(u0, u1, nu), ticks(v0, v1, nv)
    du, dv = (u1 - u0) / (nu - 1), (v1 - v0) / (nv - 1)
    rng = random.Random(seed)
    uv = []
    for i, u in enumerate(us):
        for j, v in enumerate(vs):
            if amplitude and 0 < i < nu - 1 and 0 < j < nv - 1:
                radius = amplitude * math.sqrt(rng.random())
                turn = TAU * rng.random()
                uv.append([u + radius * math.cos(turn) * du, v + radius * math.sin(turn) * dv])
            else:
                uv.append([u, v])
    cells = []
    for i in range(nu - 1):
        for j in range(nv - 1):
            a, b = i * nv + j, (i + 1) * nv + j
            c, d = b + 1, a + 1
            cells.extend([[a, b, d], [b, c, d]] if split else [[a, b, c, d]])
    return {"uv": uv, "cells": cells}


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        fail(f"cannot read {path}: {e}")


def main(args):
    usage = __doc__.split("Definitions:")[0]
    if not args:
        fail(usage)
    command, rest = args[0], args[1:]
    try:
        if command == "stats" and len(rest) in (2, 4):
            initial = None
            if len(rest) == 4:
                if rest[2] != "--initial":
                    fail(usage)
                initial = load(rest[3])
            result = stats(rest[0], load(rest[1]), initial)
        elif command in ("grid", "trigrid") and len(rest) == 3:
            result = grid(rest[0], int(rest[1]), int(rest[2]), split=command == "trigrid")
        elif command == "jitter" and len(rest) == 5:
            result = grid(rest[0], int(rest[1]), int(rest[2]), amplitude=float(rest[3]), seed=int(rest[4]))
        elif command == "surfaces" and not rest:
            result = [{"name": n, "domain": list(d)} for n, (_, d) in SURFACES.items()]
        else:
            fail(usage)
    except ValueError as e:
        fail(f"bad number: {e}")
    json.dump(result, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main(sys.argv[1:])
