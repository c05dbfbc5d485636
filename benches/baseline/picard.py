#!/usr/bin/env python3
"""The Picard iteration of beltrami in numpy/scipy: the baseline to beat.

A straightforward, vectorised implementation of what

    beltrami adapt --surface table --mesh MESH.json --stop iterations --max-iterations K

does with its default parameters (``Params::default()``): λ² = 0.002, the
coarse-grained target metric (no quadratic term, so c plays no part),
sliding boundary, 2 × 2 Gauss points, bilinear quadrilaterals. One iteration
(``src/solver/picard.rs``):

1. target metric: every interior node's reference position is the unweighted
   mean of its edge-connected neighbours; boundary nodes keep their own;
2. assembly: at each Gauss point J = ∂(u, v)/∂(ξ, η) of the reference element,
   g = JᵀJ, √g = |det J| and the diffusion tensor √g g⁻¹ (the element's own
   vertices where the reference element is degenerate); K_mn = Σ w ∇φ_m·√g g⁻¹∇φ_n
   and f_m = Σ w φ_m √g (F, G), with the Beltrami differentials F, G of the
   table surface x = (u, v, ½ tanh(80 (1/16 − (u−½)² − (v−½)²))) in closed form
   at the Gauss point's current position; K is summed by ``scipy.sparse.coo_matrix``;
3. linear: for each coordinate its own free set (sliding: a node on an edge
   v = const has u free and v fixed, on u = const the reverse, corners fixed),
   K_ff a_f = −λ² f_f − K_fd a_d, solved by ``scipy.sparse.linalg.spsolve``
   (SuperLU), or by CG preconditioned with pyamg's smoothed-aggregation solver
   to ‖r‖ ≤ 1e-10 ‖b‖ from the current nodes (beltrami's MG_RTOL);
4. fold guard: a step that makes a cell degenerate (a corner cross product
   ≤ 1e-8 × the longest edge², or folded) that was not before, or leaves the
   domain, is halved up to 12 times;
5. quality: positions on the surface and the mean deviation from
   orthogonality over all corners (what beltrami watches every iteration).

Differences from beltrami, none of which changes the iterate beyond rounding:
the sums run in another order (so values differ in the last bits); spsolve
solves each system exactly where beltrami, above 3 × 10⁴ unknowns, runs
multigrid CG to 1e-10 of ‖b‖; pyamg's hierarchy is built anew every
iteration where beltrami keeps its own across iterations (the pyamg phase is
split into setup and solve); mesh checks and reorientation are skipped (the
input must be a counter-clockwise all-quad mesh on [0, 1]², such as
``mesh_quality.py grid table NU NV`` writes).

Usage: picard.py MESH.json [--iterations K] [--solver spsolve|pyamg]
                 [--lambda2 X] [--out OUT.json] [--json]
"""

import argparse
import json
import sys
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

LAMBDA2 = 0.002  # beltrami's DEFAULT_LAMBDA2
TABLE_A = 0.5
DOMAIN = (0.0, 1.0, 0.0, 1.0)  # the table's (u0, u1, v0, v1)
TOL = 1e-9 * max(DOMAIN[1] - DOMAIN[0], DOMAIN[3] - DOMAIN[2], 1.0)
DEGENERATE_RATIO = 1e-8
MAX_HALVINGS = 12
MG_RTOL = 1e-10

# Bilinear shape functions on [-1, 1]², nodes counter-clockwise from (-1, -1),
# at the 2 × 2 Gauss points in beltrami's order (ξ outer, η inner).
_S = np.array([(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)])
_G = 1.0 / np.sqrt(3.0)
GAUSS = [(xi, eta) for xi in (-_G, _G) for eta in (-_G, _G)]
PHI = np.array([0.25 * (1 + _S[:, 0] * xi) * (1 + _S[:, 1] * eta) for xi, eta in GAUSS])  # (4 q, 4 n)
DPHI = np.array(
    [
        np.stack([0.25 * _S[:, 0] * (1 + _S[:, 1] * eta), 0.25 * _S[:, 1] * (1 + _S[:, 0] * xi)], axis=1)
        for xi, eta in GAUSS
    ]
)  # (4 q, 4 n, 2 α)
WEIGHT = 1.0  # every 2 × 2 Gauss weight is 1 × 1
# ∇φ_m·A∇φ_n = a11 M11 + a12 M12 + a22 M22 with these 4 × 4 matrices per point
M11 = np.einsum("qm,qn->qmn", DPHI[:, :, 0], DPHI[:, :, 0])
M22 = np.einsum("qm,qn->qmn", DPHI[:, :, 1], DPHI[:, :, 1])
M12 = np.einsum("qm,qn->qmn", DPHI[:, :, 0], DPHI[:, :, 1])
M12 = M12 + M12.transpose(0, 2, 1)


def table_jet(u, v):
    """Derivatives of x = (u, v, a tanh s), s = 80 (1/16 − du² − dv²), as beltrami's catalog."""
    du, dv = u - 0.5, v - 0.5
    s = 80.0 * (1.0 / 16.0 - du * du - dv * dv)
    m = np.expm1(-2.0 * np.abs(s))
    t = np.copysign(-m / (2.0 + m), s)
    t1 = 4.0 * (1.0 + m) / ((2.0 + m) * (2.0 + m))
    t2 = -2.0 * t * t1
    su, sv, sss = -160.0 * du, -160.0 * dv, -160.0
    zu, zv = TABLE_A * t1 * su, TABLE_A * t1 * sv
    zuu = TABLE_A * (t2 * su * su + t1 * sss)
    zuv = TABLE_A * t2 * su * sv
    zvv = TABLE_A * (t2 * sv * sv + t1 * sss)
    return t, zu, zv, zuu, zuv, zvv


def beltrami_fg(u, v):
    """Beltrami differentials F, G (METHOD.md), as beltrami's metric_terms, for a graph z(u, v)."""
    _, zu, zv, zuu, zuv, zvv = table_jet(u, v)
    # x_u = (1, 0, zu), x_v = (0, 1, zv), second derivatives (0, 0, z..)
    huu, huv, hvv = 1.0 + zu * zu, zu * zv, 1.0 + zv * zv
    det = huu * hvv - huv * huv
    huu_u, huu_v = 2.0 * zuu * zu, 2.0 * zuv * zu
    huv_u, huv_v = zuu * zv + zu * zuv, zuv * zv + zu * zvv
    hvv_u, hvv_v = 2.0 * zuv * zv, 2.0 * zvv * zv
    det_u = huu_u * hvv + huu * hvv_u - 2.0 * huv * huv_u
    det_v = huu_v * hvv + huu * hvv_v - 2.0 * huv * huv_v
    s = np.sqrt(det)

    def d(q, dq, ddet):
        return dq / s - q * ddet / (2.0 * det * s)

    f = (d(hvv, hvv_u, det_u) - d(huv, huv_v, det_v)) / s
    g = (d(huu, huu_v, det_v) - d(huv, huv_u, det_u)) / s
    return f, g


def positions(uv):
    t = table_jet(uv[:, 0], uv[:, 1])[0]
    return np.column_stack([uv[:, 0], uv[:, 1], TABLE_A * t])


class Problem:
    """Topology, boundary constraints and the COO indices of K: built once (beltrami's setup)."""

    def __init__(self, uv, cells):
        n = len(uv)
        self.n, self.cells = n, cells
        a = cells.ravel()
        b = np.roll(cells, -1, axis=1).ravel()
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        keys, counts = np.unique(lo * n + hi, return_counts=True)
        e0, e1 = keys // n, keys % n
        adj = sp.coo_matrix((np.ones(2 * len(keys)), (np.r_[e0, e1], np.r_[e1, e0])), shape=(n, n)).tocsr()
        self.adjacency = adj
        self.degree = np.asarray(adj.sum(axis=1)).ravel()
        boundary = np.zeros(n, bool)
        boundary[e0[counts == 1]] = True
        boundary[e1[counts == 1]] = True
        unused = np.ones(n, bool)
        unused[a] = False
        self.keep = boundary | unused  # nodes whose reference position is their own
        u0, u1, v0, v1 = DOMAIN
        on_u = (np.abs(uv[:, 0] - u0) <= TOL) | (np.abs(uv[:, 0] - u1) <= TOL)
        on_v = (np.abs(uv[:, 1] - v0) <= TOL) | (np.abs(uv[:, 1] - v1) <= TOL)
        on_any = on_u | on_v
        self.fixed = [
            unused | (boundary & (on_u | ~on_any)),
            unused | (boundary & (on_v | ~on_any)),
        ]
        self.rows = np.repeat(cells, 4, axis=1).ravel()  # (cell, m, n) → row m
        self.cols = np.tile(cells, (1, 4)).ravel()  # → column n
        self.degenerate = degenerate(uv, cells)

    def reference(self, uv):
        ref = (self.adjacency @ uv) / np.maximum(self.degree, 1)[:, None]
        ref[self.keep] = uv[self.keep]
        return ref


def degenerate(uv, cells):
    """beltrami's is_degenerate for every cell: folded, or a corner cross product ≤ 1e-8 × longest edge²."""
    p = uv[cells]  # (m, 4, 2)
    q = np.roll(p, -1, axis=1)
    r = np.roll(p, 1, axis=1)
    cross = (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (r[..., 0] - p[..., 0]) * (q[..., 1] - p[..., 1])
    edge_sq = ((q - p) ** 2).sum(axis=2)
    return cross.min(axis=1) <= DEGENERATE_RATIO * edge_sq.max(axis=1)


def assemble(prob, uv, ref):
    """K (CSR, all nodes) and f (n × 2), vectorised over cells and Gauss points."""
    cells = prob.cells
    cur, rv = uv[cells], ref[cells]  # (m, 4, 2)
    ke = np.zeros((len(cells), 4, 4))
    fe = np.zeros((len(cells), 4, 2))
    for q in range(4):
        dphi = DPHI[q]
        jac = np.einsum("mni,na->mia", rv, dphi)
        jac_cur = np.einsum("mni,na->mia", cur, dphi)
        pos = PHI[q] @ cur  # (m, 2)
        det_j = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
        g11 = jac[:, 0, 0] ** 2 + jac[:, 1, 0] ** 2
        g12 = jac[:, 0, 0] * jac[:, 0, 1] + jac[:, 1, 0] * jac[:, 1, 1]
        g22 = jac[:, 0, 1] ** 2 + jac[:, 1, 1] ** 2
        sqrt_g = np.abs(det_j)
        bad = ~(sqrt_g > 1e-12 * (g11 + g22))
        if bad.any():  # degenerate reference element: the element's own vertices
            j = jac_cur[bad]
            det_c = j[:, 0, 0] * j[:, 1, 1] - j[:, 0, 1] * j[:, 1, 0]
            g11[bad] = j[:, 0, 0] ** 2 + j[:, 1, 0] ** 2
            g12[bad] = j[:, 0, 0] * j[:, 0, 1] + j[:, 1, 0] * j[:, 1, 1]
            g22[bad] = j[:, 0, 1] ** 2 + j[:, 1, 1] ** 2
            sqrt_g[bad] = np.abs(det_c)
            if not (sqrt_g[bad] > 1e-12 * (g11[bad] + g22[bad])).all():
                raise RuntimeError("a cell and its reference element are degenerate")
        a11, a12, a22 = g22 / sqrt_g, -g12 / sqrt_g, g11 / sqrt_g
        ke += WEIGHT * (a11[:, None, None] * M11[q] + a12[:, None, None] * M12[q] + a22[:, None, None] * M22[q])
        f, g = beltrami_fg(pos[:, 0], pos[:, 1])
        s = WEIGHT * PHI[q][None, :] * sqrt_g[:, None]  # (m, 4)
        fe[:, :, 0] += s * f[:, None]
        fe[:, :, 1] += s * g[:, None]
    k = sp.coo_matrix((ke.ravel(), (prob.rows, prob.cols)), shape=(prob.n, prob.n)).tocsr()
    flat = cells.ravel()
    rhs = np.column_stack([np.bincount(flat, weights=fe[:, :, c].ravel(), minlength=prob.n) for c in (0, 1)])
    return k, rhs


def solve(prob, k, rhs, uv, lambda2, solver, times):
    """The two reduced systems; returns the next nodes."""
    nxt = uv.copy()
    for c in (0, 1):
        fixed = prob.fixed[c]
        free = ~fixed
        kf = k[free]
        k_ff = kf[:, free]
        b = -lambda2 * rhs[free, c] - kf[:, fixed] @ uv[fixed, c]
        if solver == "spsolve":
            nxt[free, c] = spla.spsolve(k_ff.tocsc(), b)
        else:
            import pyamg

            t0 = time.perf_counter()
            ml = pyamg.smoothed_aggregation_solver(k_ff.tocsr())
            t1 = time.perf_counter()
            residuals = []
            x = ml.solve(b, x0=uv[free, c].copy(), tol=MG_RTOL, accel="cg", maxiter=200, residuals=residuals)
            t2 = time.perf_counter()
            times["amg_setup"] += t1 - t0
            times["amg_solve"] += t2 - t1
            times["cg_iterations"] += len(residuals) - 1
            nxt[free, c] = x
    return nxt


def outside(uv):
    u0, u1, v0, v1 = DOMAIN
    return bool(
        ((uv[:, 0] < u0 - TOL) | (uv[:, 0] > u1 + TOL) | (uv[:, 1] < v0 - TOL) | (uv[:, 1] > v1 + TOL)).any()
    )


def creates_fold(prob, nxt):
    return outside(nxt) or bool((degenerate(nxt, prob.cells) & ~prob.degenerate).any())


def mean_deviation(uv, cells):
    """Mean |corner angle − 90°| over all corners (3-D edges) and the folded-cell count."""
    x = positions(uv)[cells]  # (m, 4, 3)
    e1 = np.roll(x, -1, axis=1) - x
    e2 = np.roll(x, 1, axis=1) - x
    n1, n2 = np.linalg.norm(e1, axis=2), np.linalg.norm(e2, axis=2)
    ok = (n1 > 0) & (n2 > 0)
    cos = np.clip((e1 * e2).sum(axis=2) / np.where(ok, n1 * n2, 1.0), -1.0, 1.0)
    dev = np.abs(np.degrees(np.arccos(cos)) - 90.0)
    p = uv[cells]
    q, r = np.roll(p, -1, axis=1), np.roll(p, 1, axis=1)
    area = (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (r[..., 0] - p[..., 0]) * (q[..., 1] - p[..., 1])
    return dev[ok].mean(), int((area <= 0).any(axis=1).sum())


PHASES = ["target_metric", "assembly", "linear", "fold_guard", "quality"]


def run(uv, cells, iterations, lambda2, solver):
    t0 = time.perf_counter()
    prob = Problem(uv, cells)
    times = dict.fromkeys(PHASES + ["amg_setup", "amg_solve", "cg_iterations"], 0.0)
    times["setup"] = time.perf_counter() - t0
    history = []
    cur = uv
    for _ in range(iterations):
        clock = time.perf_counter()

        def lap(phase):
            nonlocal clock
            now = time.perf_counter()
            times[phase] += now - clock
            clock = now

        ref = prob.reference(cur)
        lap("target_metric")
        k, rhs = assemble(prob, cur, ref)
        lap("assembly")
        nxt = solve(prob, k, rhs, cur, lambda2, solver, times)
        lap("linear")
        if not np.isfinite(nxt).all():
            raise RuntimeError("non-finite node coordinates")
        step = 1.0
        if creates_fold(prob, nxt):
            for _ in range(MAX_HALVINGS):
                step *= 0.5
                trial = cur + step * (nxt - cur)
                if not creates_fold(prob, trial):
                    nxt = trial
                    break
            else:
                raise RuntimeError("the fold guard stops the run (beltrami would too)")
        displacement = float(np.hypot(*(nxt - cur).T).max())
        cur = nxt
        prob.degenerate = degenerate(cur, cells)
        lap("fold_guard")
        mean, folded = mean_deviation(cur, cells)
        lap("quality")
        history.append({"displacement": displacement, "mean_deviation_deg": mean, "folded_cells": folded, "step": step})
    return cur, times, history


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mesh")
    ap.add_argument("--iterations", type=int, default=1)
    ap.add_argument("--solver", choices=["spsolve", "pyamg"], default="spsolve")
    ap.add_argument("--lambda2", type=float, default=LAMBDA2)
    ap.add_argument("--out", help="write the last iterate as a JSON mesh")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of a line")
    args = ap.parse_args(argv)
    with open(args.mesh) as fh:
        doc = json.load(fh)
    uv = np.array(doc["uv"], dtype=float)
    if any(len(c) != 4 for c in doc["cells"]):
        sys.exit("picard.py: the baseline takes quadrilateral meshes only")
    cells = np.array(doc["cells"], dtype=np.int64)
    cur, times, history = run(uv, cells, args.iterations, args.lambda2, args.solver)
    k = args.iterations
    per = {p: 1e3 * times[p] / k for p in PHASES}
    total = sum(per.values())
    result = {
        "solver": args.solver,
        "nodes": len(uv),
        "cells": len(cells),
        "iterations": k,
        "setup_s": times["setup"],
        "ms_per_iteration": per,
        "total_ms_per_iteration": total,
        "final_mean_deviation_deg": history[-1]["mean_deviation_deg"],
        "history": history,
    }
    if args.solver == "pyamg":
        result["amg_setup_ms_per_iteration"] = 1e3 * times["amg_setup"] / k
        result["amg_solve_ms_per_iteration"] = 1e3 * times["amg_solve"] / k
        result["cg_iterations_per_solve"] = times["cg_iterations"] / (2 * k)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump({"uv": cur.tolist(), "cells": cells.tolist()}, fh)
    if args.json:
        print(json.dumps(result))
    else:
        phases = " ".join(f"{p} {per[p]:.1f}" for p in PHASES)
        print(f"{args.solver}: {len(uv)} nodes, {k} iterations, {total:.1f} ms per iteration ({phases})")


if __name__ == "__main__":
    main(sys.argv[1:])
