#!/usr/bin/env python3
"""Stream generated grasps through one `grasp analyze --input jsonl -` process and read the
reports back by id: the pattern for samplers and dataset pipelines (README, "Scripting").

    python3 docs/stream.py [N [GRASP]]     # N grasps (default 100000), GRASP the binary

Standard library only. One process analyses every grasp on all cores; the reports come
back in input order, each with its "id"; error records carry the id too.
"""
import json
import math
import random
import subprocess
import sys
import threading
import time


def sample(i, rng):
    """Four point contacts on the unit sphere, normals roughly inward."""
    contacts = []
    for _ in range(4):
        p = [rng.gauss(0.0, 1.0) for _ in range(3)]
        r = math.sqrt(sum(x * x for x in p))
        p = [x / r for x in p]
        contacts.append({
            "position": p,
            "normal": [-x + 0.3 * rng.uniform(-1.0, 1.0) for x in p],
        })
    return {
        "id": f"grasp-{i}",
        "defaults": {"type": "point-with-friction", "mu": 0.5},
        "contact": contacts,
    }


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 100_000
    exe = sys.argv[2] if len(sys.argv) > 2 else "grasp"
    rng = random.Random(0)
    grasps = [sample(i, rng) for i in range(n)]

    start = time.perf_counter()
    proc = subprocess.Popen(
        [exe, "analyze", "--input", "jsonl", "-"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1 << 16,
    )

    def feed():
        for g in grasps:
            proc.stdin.write(json.dumps(g) + "\n")
        proc.stdin.close()

    writer = threading.Thread(target=feed)
    writer.start()
    verdicts = {}
    for line in proc.stdout:
        report = json.loads(line)
        verdicts[report["id"]] = report.get("force_closure")  # None for an error record
    writer.join()
    proc.wait()
    elapsed = time.perf_counter() - start

    closed = sum(1 for v in verdicts.values() if v)
    assert len(verdicts) == n, "every grasp comes back, by id"
    print(f"{n} grasps, {closed} force-closure, {elapsed:.2f} s, {n / elapsed:,.0f} grasps/s")


if __name__ == "__main__":
    main()
