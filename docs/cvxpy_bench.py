#!/usr/bin/env python3
"""Time a careful Python + cvxpy loop against `grasp analyze` on the same generated grasps,
in the same run (README, "Speed").

    cargo build --release && python3 docs/cvxpy_bench.py [--files 2000] [--grasp target/release/grasp]

Needs numpy and cvxpy (with its bundled CLARABEL solver). The grasps are those of
`benches/analyze.rs` (`sphere_grasp`): k point contacts with friction (mu = 0.5) on the unit
sphere, on a golden spiral, normals tilted a little. For each the script builds G from the
frames of theory §2 and solves the margin program of theory §4 (exact cones) with cvxpy,
checking that its margin agrees with grasp's; then it times

  1. the loop: read each four-contact file's grasp, build G, solve, in Python (files/s);
  2. cvxpy's `problem.solve()` alone at k = 1024 (canonicalisation and solve, no parsing);
  3. `grasp analyze` on the same files (one process, both cores) and on the k = 1024 file
     (the whole process),

and prints the ratios. Only the ratios carry over to other machines.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import cvxpy as cp
import numpy as np

MU = 0.5


def sphere_grasp(k):
    """The contacts of benches/analyze.rs's sphere_grasp(k, "point-with-friction")."""
    golden = math.pi * (3.0 - math.sqrt(5.0))
    contacts = []
    for i in range(k):
        z = 1.0 - 2.0 * (i + 0.5) / k
        r = math.sqrt(1.0 - z * z)
        sn, cs = math.sin(golden * i), math.cos(golden * i)
        p = [r * cs, r * sn, z]
        n = [-p[0] + 0.1 * sn, -p[1] + 0.1 * cs, -p[2]]
        contacts.append((p, n))
    return contacts


def toml_text(contacts):
    s = f'[defaults]\ntype = "point-with-friction"\nmu = {MU}\n'
    for p, n in contacts:
        s += "[[contact]]\nposition = [%r, %r, %r]\nnormal = [%r, %r, %r]\n" % (*p, *n)
    return s


def frame(n):
    """Theory §2: z = n/|n|; e = the axis with the smallest |n_j|; x = n × e normalised."""
    z = np.asarray(n, float) / np.linalg.norm(n)
    j = int(np.argmin(np.abs(z)))
    e = np.zeros(3)
    e[j] = 1.0
    x = np.cross(z, e)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def grasp_map(contacts):
    cols = []
    for p, n in contacts:
        r = frame(n)
        p = np.asarray(p, float)
        for j in range(3):
            c = r[:, j]
            cols.append(np.concatenate([c, np.cross(p, c)]))
    return np.column_stack(cols)


def margin(contacts):
    """Theory §4 for point contacts with friction: max s, G f = 0, Σ f_n = 1,
    ‖(f1, f2)‖ ≤ μ f3 − s."""
    g = grasp_map(contacts)
    k = len(contacts)
    f = cp.Variable(3 * k)
    s = cp.Variable()
    cons = [g @ f == 0, cp.sum(f[2::3]) == 1]
    for i in range(k):
        cons.append(cp.SOC(MU * f[3 * i + 2] - s, f[3 * i : 3 * i + 2]))
    prob = cp.Problem(cp.Maximize(s), cons)
    return prob


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--files", type=int, default=2000, help="four-contact files in the loop")
    ap.add_argument("--grasp", default="target/release/grasp")
    args = ap.parse_args()
    if not os.path.exists(args.grasp):
        sys.exit(f"{args.grasp} not found: run `cargo build --release` first")

    with tempfile.TemporaryDirectory() as d:
        # The same four-contact grasp, perturbed per file (a different spiral phase), as in
        # benches/batch.rs: every file its own grasp.
        paths, grasps = [], []
        for i in range(args.files):
            cs = sphere_grasp(4)
            a = 0.001 * i
            cs = [([p[0] * math.cos(a) - p[1] * math.sin(a), p[0] * math.sin(a) + p[1] * math.cos(a), p[2]],
                   [n[0] * math.cos(a) - n[1] * math.sin(a), n[0] * math.sin(a) + n[1] * math.cos(a), n[2]])
                  for p, n in cs]
            path = os.path.join(d, f"g{i:05}.toml")
            with open(path, "w") as fh:
                fh.write(toml_text(cs))
            paths.append(path)
            grasps.append(cs)
        big = os.path.join(d, "k1024.toml")
        with open(big, "w") as fh:
            fh.write(toml_text(sphere_grasp(1024)))

        # Agreement first: cvxpy's margins against grasp's.
        out = subprocess.run([args.grasp, "analyze", *paths[:20], big], capture_output=True, text=True, check=True)
        ours = [json.loads(line)["closure"]["margin"] for line in out.stdout.splitlines()]
        theirs = []
        for cs in grasps[:20] + [sphere_grasp(1024)]:
            prob = margin(cs)
            prob.solve(solver=cp.CLARABEL)
            theirs.append(prob.value)
        worst = max(abs(a - b) for a, b in zip(ours, theirs))
        print(f"margins agree with cvxpy to {worst:.1e} on {len(ours)} grasps")

        # 1. The Python loop: parse the file's numbers, build G, pose and solve.
        def loop():
            for path in paths:
                with open(path) as fh:
                    lines = fh.read().splitlines()
                cs, p = [], None
                for line in lines:
                    if line.startswith("position"):
                        p = json.loads(line.split("=", 1)[1])
                    elif line.startswith("normal"):
                        cs.append((p, json.loads(line.split("=", 1)[1])))
                margin(cs).solve(solver=cp.CLARABEL)

        _, t_loop = timed(loop)
        # 2. cvxpy's solve alone at k = 1024 (best of 3).
        prob = margin(sphere_grasp(1024))
        t_solve = min(timed(lambda: prob.solve(solver=cp.CLARABEL))[1] for _ in range(3))
        # 3. grasp analyze: the files (one process, both cores), and the k = 1024 file.
        _, t_ours = timed(lambda: subprocess.run([args.grasp, "analyze", *paths], stdout=subprocess.DEVNULL, check=True))
        t_big = min(timed(lambda: subprocess.run([args.grasp, "analyze", big], stdout=subprocess.DEVNULL, check=True))[1]
                    for _ in range(3))

    n = args.files
    print(f"Python + cvxpy loop, {n} four-contact files: {n / t_loop:,.0f} files/s")
    print(f"grasp analyze, the same files:            {n / t_ours:,.0f} files/s  ({t_loop / t_ours:.0f}x)")
    print(f"cvxpy solve alone, k = 1024:              {t_solve * 1e3:.1f} ms")
    print(f"grasp analyze process, k = 1024:          {t_big * 1e3:.1f} ms  ({t_big / t_solve:.2f} of cvxpy's solve)")


if __name__ == "__main__":
    main()
