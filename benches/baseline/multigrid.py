#!/usr/bin/env python3
"""Geometric multigrid against smoothed aggregation on the table's reduced systems.

The issue's choice between "aggregation AMG or geometric multigrid on
structured grids", measured on the systems beltrami solves: the u- and
v-systems of one Picard iteration (picard.py's assembly, the sliding
boundary) on a structured NU × NV grid of the table surface, as
``mesh_quality.py grid table NU NV`` writes it (node i·NV + j at
(u_i, v_j)).

Hierarchies, each with the smoother of beltrami's multigrid (damped Jacobi,
ω = 2 / (ρ/5 + ρ) with ρ = 1.1 × a 10-step estimate of ρ(D⁻¹A), one sweep
before and one after; at most 500 unknowns on the coarsest level, solved
exactly):

- ``gmg``: geometric multigrid. A reduced system's unknowns form a logically
  rectangular sub-grid: the u-system has the columns 1 … NU−2 (its ends are
  fixed in u) and every row (its ends slide in u), the v-system the reverse.
  P is the tensor product of 1-D linear interpolation in each direction
  (coarse nodes at the odd local indices of a direction whose ends are
  fixed, at the even ones and the last of a direction whose ends are free),
  the coarse operators the Galerkin products Pᵀ A P.
- ``sa``: pyamg's smoothed aggregation (its defaults otherwise).
- ``sa_shared_p``: one smoothed-aggregation prolongator for both systems:
  pyamg's finest P of K on the union of the two free sets (every node but
  the corners), its rows restricted to the system's unknowns, then the
  system's own Galerkin product and pyamg's smoothed aggregation below it
  (one setup of the finest level for two systems).

For each: CG iterations to ‖r‖ ≤ 1e-10 ‖b‖ (beltrami's MG_RTOL) from the
current nodes, as the first iteration of a run solves; the same from the
current nodes plus one full-multigrid cycle (F-cycle: the residual
restricted to every level, the coarsest solved, then on each level up the
coarser correction interpolated and one V-cycle); operator complexity; the
multiply-adds of the Galerkin products (A P, then Pᵀ (A P)) per nonzero of
the finest matrix; nonzeros of the finest P per row; the level sizes.

Usage: multigrid.py MESH.json NU NV [--iterations K]
  K > 0: first run K iterations of picard.py (pyamg) and measure the systems
  of the iteration after them.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pyamg
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from pyamg.multilevel import MultilevelSolver
from pyamg.relaxation.smoothing import change_smoothers
from pyamg.util.linalg import approximate_spectral_radius

sys.path.insert(0, str(Path(__file__).resolve().parent))
import picard  # noqa: E402

CHEBYSHEV_LOWER = 0.2  # beltrami's amg::CHEBYSHEV_LOWER
RHO_SAFETY = 1.1  # beltrami's amg::RHO_SAFETY
MAX_COARSE = 500


def interpolation_1d(n, fixed_ends):
    """Linear interpolation of a line of n nodes from every other one: (n × n_c, n_c)."""
    if fixed_ends:
        coarse = list(range(1, n, 2))
    else:
        coarse = list(range(0, n, 2))
        if coarse[-1] != n - 1:
            coarse.append(n - 1)
    at = {f: c for c, f in enumerate(coarse)}
    entries = []  # (fine, coarse, weight)
    for f in range(n):
        if f in at:
            entries.append((f, at[f], 1.0))
            continue
        # between two coarse nodes, or beside one and a fixed end (zero)
        entries += [(f, at[g], 0.5) for g in (f - 1, f + 1) if g in at]
    rows, cols, vals = zip(*entries)
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, len(coarse))), len(coarse)


def geometric(a, ni, nj, fixed_i, fixed_j):
    levels = []
    while a.shape[0] > MAX_COARSE and ni > 2 and nj > 2:
        pi, ci = interpolation_1d(ni, fixed_i)
        pj, cj = interpolation_1d(nj, fixed_j)
        level = MultilevelSolver.Level()
        level.A, level.P = a, sp.kron(pi, pj, format="csr")
        level.R = level.P.T.tocsr()
        levels.append(level)
        a = (level.R @ a @ level.P).tocsr()
        ni, nj = ci, cj
    level = MultilevelSolver.Level()
    level.A = a
    levels.append(level)
    return MultilevelSolver(levels, coarse_solver="splu")


def with_beltrami_smoother(ml):
    sweeps = []
    for level in ml.levels[:-1]:
        scale = sp.diags(1.0 / np.sqrt(level.A.diagonal()))
        scaled = (scale @ level.A @ scale).tocsr()  # D^-1/2 A D^-1/2: the spectrum of D⁻¹A
        rho = RHO_SAFETY * approximate_spectral_radius(scaled, maxiter=10, symmetric=True)
        sweeps.append(("jacobi", {"omega": 2.0 / (CHEBYSHEV_LOWER * rho + rho), "iterations": 1}))
    change_smoothers(ml, sweeps, sweeps)
    return ml


def cg(a, b, x, precondition, rtol=picard.MG_RTOL, max_iterations=500):
    """Preconditioned CG from x to ‖r‖ ≤ rtol ‖b‖: the iterations it took."""
    x = x.copy()
    r = b - a @ x
    target = rtol * np.linalg.norm(b)
    z = precondition(r)
    p, rz = z.copy(), r @ z
    for it in range(max_iterations):
        if np.linalg.norm(r) <= target:
            return it
        q = a @ p
        alpha = rz / (p @ q)
        x += alpha * p
        r -= alpha * q
        z = precondition(r)
        rz, rz_old = r @ z, rz
        p = z + (rz / rz_old) * p
    raise RuntimeError("CG did not converge")


def full_multigrid(ml, r):
    """One F-cycle for A e = r from zero."""
    rhs = [r]
    for level in ml.levels[:-1]:
        rhs.append(level.R @ rhs[-1])
    e = spla.spsolve(ml.levels[-1].A.tocsc(), rhs[-1])
    for k in range(len(ml.levels) - 2, -1, -1):
        e = ml.levels[k].P @ e
        below = MultilevelSolver(ml.levels[k:], coarse_solver="splu")
        e = below.solve(rhs[k], x0=e, maxiter=1, tol=1e-300, cycle="V")
    return e


def with_finest_prolongator(a, p):
    """A hierarchy for a with the given finest P, smoothed aggregation below it."""
    level = MultilevelSolver.Level()
    level.A, level.P = a, p.tocsr()
    level.R = level.P.T.tocsr()
    below = pyamg.smoothed_aggregation_solver((level.R @ a @ level.P).tocsr(), max_coarse=MAX_COARSE)
    return MultilevelSolver([level] + list(below.levels), coarse_solver="splu")


def multiply_adds(a, b):
    """Multiply-adds of the sparse product a @ b: Σ over a's entries (i, k) of nnz(b's row k)."""
    return int(np.diff(b.tocsr().indptr)[a.tocsr().indices].sum())


def measure(name, ml, a, b, x0):
    v_cycle = ml.aspreconditioner(cycle="V")
    start = x0 + full_multigrid(ml, b - a @ x0)
    galerkin = sum(
        multiply_adds(lv.A, lv.P) + multiply_adds(lv.R, lv.A @ lv.P) for lv in ml.levels[:-1]
    )
    return {
        "hierarchy": name,
        "cg_from_nodes": cg(a, b, x0, lambda r: v_cycle @ r),
        "cg_after_full_multigrid": cg(a, b, start, lambda r: v_cycle @ r),
        "operator_complexity": round(ml.operator_complexity(), 3),
        "galerkin_multiply_adds_per_nnz": round(galerkin / a.nnz, 2),
        "finest_p_nnz_per_row": round(ml.levels[0].P.nnz / a.shape[0], 2),
        "sizes": [lv.A.shape[0] for lv in ml.levels],
    }


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mesh")
    ap.add_argument("nu", type=int)
    ap.add_argument("nv", type=int)
    ap.add_argument("--iterations", type=int, default=0)
    args = ap.parse_args(argv)
    np.random.seed(0)  # pyamg's estimates of ρ start from np.random: the same counts every run
    with open(args.mesh) as fh:
        doc = json.load(fh)
    uv = np.array(doc["uv"], dtype=float)
    cells = np.array(doc["cells"], dtype=np.int64)
    nu, nv = args.nu, args.nv
    grid = np.stack(np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv), indexing="ij"), axis=-1)
    if uv.shape != (nu * nv, 2) or not np.allclose(uv, grid.reshape(-1, 2), atol=1e-12):
        sys.exit("multigrid.py: the mesh is not mesh_quality.py's NU x NV grid of the table")
    if args.iterations:
        uv, _, _ = picard.run(uv, cells, args.iterations, picard.LAMBDA2, "pyamg")
    prob = picard.Problem(uv, cells)
    k, rhs = picard.assemble(prob, uv, prob.reference(uv))
    # (sub-grid rows, columns, ends of a row fixed?, ends of a column fixed?)
    shapes = [(nu - 2, nv, True, False), (nu, nv - 2, False, True)]
    union = ~prob.fixed[0] | ~prob.fixed[1]
    k_union = k[union][:, union].tocsr()
    p_union = pyamg.smoothed_aggregation_solver(k_union, max_coarse=MAX_COARSE).levels[0].P.tocsr()
    for c, (ni, nj, fixed_i, fixed_j) in enumerate(shapes):
        fixed = prob.fixed[c]
        free = ~fixed
        kf = k[free]
        a = kf[:, free].tocsr()
        b = -picard.LAMBDA2 * rhs[free, c] - kf[:, fixed] @ uv[fixed, c]
        x0 = uv[free, c].copy()
        assert a.shape[0] == ni * nj
        # the system's unknowns among the union's, in the union's numbering
        rows = np.flatnonzero(free[union])
        for name, ml in (
            ("gmg", geometric(a, ni, nj, fixed_i, fixed_j)),
            ("sa", pyamg.smoothed_aggregation_solver(a, max_coarse=MAX_COARSE)),
            ("sa_shared_p", with_finest_prolongator(a, p_union[rows])),
        ):
            row = measure(name, with_beltrami_smoother(ml), a, b, x0)
            print(json.dumps({"nodes": nu * nv, "after": args.iterations, "system": "uv"[c], **row}))


if __name__ == "__main__":
    main(sys.argv[1:])
