#!/usr/bin/env python3
"""Cross-check of the test suite's oracle against a second, outside checker.

  .ci/oracles_agree.py BELTRAMI CHECKER

BELTRAMI is the release binary, CHECKER an independent mesh checker with the
same command line as tests/oracle/mesh_check.py (`stats`, `grid`, `trigrid`,
`jitter`), such as the one the project was given beside its checkout. Both
judge the same few meshes (grids of either, jittered and folded grids,
adapted quads and Delaunay triangles); the script fails, naming the mesh and
the field, where they disagree. The outside checker rounds its angles to four
decimals, so angles agree to 6e-5 degrees; counts agree exactly.
"""

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ORACLE = Path(__file__).resolve().parent.parent / "tests" / "oracle" / "mesh_check.py"
ANGLES = ("mean_deviation_deg", "std_deviation_deg", "min_angle_deg", "max_angle_deg")
COUNTS = (
    "nodes",
    "cells",
    "folded_cells",
    "degenerate_corners",
    "nodes_outside_domain",
    "topology_changed",
    "boundary_nodes_left_boundary",
)


def run(*args, cwd):
    out = subprocess.run(args, cwd=cwd, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"{' '.join(map(str, args))} failed ({out.returncode}):\n{out.stderr}")
    return out.stdout


def write(cwd, name, text):
    (Path(cwd) / name).write_text(text)
    return name


def agree(what, ours, theirs, problems):
    for key in ANGLES:
        if abs(ours[key] - theirs[key]) > 6e-5:
            problems.append(f"{what}: {key} {ours[key]} against {theirs[key]}")
    for key in COUNTS:
        if ours.get(key) != theirs.get(key):
            problems.append(f"{what}: {key} {ours.get(key)} against {theirs.get(key)}")


def main(beltrami, checker):
    beltrami = str(Path(beltrami).resolve())
    problems = []
    with tempfile.TemporaryDirectory() as cwd:
        oracle = ("python3", str(ORACLE))
        other = ("python3", str(Path(checker).resolve()))
        meshes = []  # (surface, mesh file, initial mesh file or None)
        for command, surface, nu, nv, extra in (
            ("grid", "corkscrew", "101", "51", ()),
            ("trigrid", "corkscrew", "31", "16", ()),
            ("jitter", "plane", "41", "41", ("0.55", "7")),
            ("grid", "table", "21", "21", ()),
        ):
            args = (command, surface, nu, nv, *extra)
            ours = write(cwd, f"ours-{command}-{surface}.json", run(*oracle, *args, cwd=cwd))
            theirs = write(cwd, f"theirs-{command}-{surface}.json", run(*other, *args, cwd=cwd))
            meshes += [(surface, ours, None), (surface, theirs, None)]
            if command != "jitter":
                a, b = (json.loads((Path(cwd) / n).read_text()) for n in (ours, theirs))
                apart = max(max(abs(p[0] - q[0]), abs(p[1] - q[1])) for p, q in zip(a["uv"], b["uv"]))
                if a["cells"] != b["cells"] or len(a["uv"]) != len(b["uv"]) or apart > 1e-12:
                    problems.append(f"{command} {surface}: the two grids differ (nodes {apart} apart)")
        run(beltrami, "adapt", "--surface", "corkscrew", "--mesh", "ours-grid-corkscrew.json",
            "--lambda2", "0.002", "--stop", "iterations", "--max-iterations", "100",
            "-o", "adapted-quads.json", "-q", cwd=cwd)
        meshes.append(("corkscrew", "adapted-quads.json", "ours-grid-corkscrew.json"))
        run(beltrami, "adapt", "--surface", "plane", "--mesh", "ours-jitter-plane.json",
            "--lambda2", "0", "--boundary", "fixed", "-o", "unfolded.json", "-q", cwd=cwd)
        meshes.append(("plane", "unfolded.json", "ours-jitter-plane.json"))
        run(beltrami, "adapt", "--surface", "table", "--generate", "delaunay:2000:1",
            "--stop", "iterations", "--max-iterations", "5", "-o", "adapted-triangles.json",
            "-q", cwd=cwd)
        meshes.append(("table", "adapted-triangles.json", None))
        for surface, mesh, initial in meshes:
            args = ("stats", surface, mesh) + (("--initial", initial) if initial else ())
            ours = json.loads(run(*oracle, *args, cwd=cwd))
            theirs = json.loads(run(*other, *args, cwd=cwd))
            agree(f"{surface} {mesh}", ours, theirs, problems)
    if problems:
        sys.exit("the oracles disagree:\n" + "\n".join(problems))
    print(f"oracles agree on {len(meshes)} meshes")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
