#!/usr/bin/python3
"""Times scipy's linear_sum_assignment against ours on the same matrices, alternately.

Run with Debian's interpreter (it has python3-scipy):
    /usr/bin/python3 bench/hungarian_scipy.py [--bench build/bench/moreflow-bench]
                                              [--repeats 7] [--sizes 256,512,1024]

Ours runs in one `moreflow-bench hungarian --serve` process fed through a pipe (int64 n,
int64 m, n*m float32; it answers {"ms", "cost", "ok"} per instance, timing only the solve).
For every case (uniform-N: costs uniform in [0, 1); sqeuclid6-N / sqeuclid12-N: squared
Euclidean distances of standard normal 6-D / 12-D features) a fresh instance is drawn per repeat
from a fixed seed; each instance is solved by both, in alternating order (ours first on even
repeats, scipy first on odd ones), after one untimed warm-up instance. The matrix both solve is
the same float32 matrix (scipy gets its exact float64 copy). Before a time counts, our total
must equal scipy's within 1e-5 relative and our optimality certificate must hold.
Prints one JSON line per case:
    {"suite":"hungarian","case":"uniform-512","ours_ms":...,"scipy_ms":...,"speedup":...}
with medians over the repeats (speedup = scipy_ms / ours_ms). Times are the thread CPU time of
the solve by default (--clock cpu): on a shared machine, elapsed time mostly measures how often
the scheduler takes the core away, which penalises the longer-running solver; wall-clock medians
are printed beside them (ours_wall_ms, scipy_wall_ms) and --clock wall bases the speedup on them.
"""
import argparse
import json
import os
import pathlib
import struct
import subprocess
import sys
import time

import numpy as np
from scipy.optimize import linear_sum_assignment

ROOT = pathlib.Path(__file__).resolve().parent.parent


def make_instance(kind, n, rng):
    if kind == "uniform":
        return rng.random((n, n), dtype=np.float32)
    d = int(kind[len("sqeuclid"):])
    a = rng.standard_normal((n, d)).astype(np.float32).astype(np.float64)
    b = rng.standard_normal((n, d)).astype(np.float32).astype(np.float64)
    c = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return np.maximum(c, 0.0).astype(np.float32)


class Ours:
    def __init__(self, binary):
        env = dict(os.environ, OMP_NUM_THREADS="1", OMP_WAIT_POLICY="PASSIVE")
        self.proc = subprocess.Popen([binary, "hungarian", "--serve"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=env)

    def solve(self, cost32):
        n, m = cost32.shape
        self.proc.stdin.write(struct.pack("<qq", n, m))
        self.proc.stdin.write(np.ascontiguousarray(cost32).tobytes())
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            sys.exit("hungarian_scipy: moreflow-bench --serve ended early")
        return json.loads(line)

    def close(self):
        self.proc.stdin.write(struct.pack("<qq", 0, 0))
        self.proc.stdin.close()
        self.proc.wait()


def scipy_solve(cost32):
    """(wall ms, thread CPU ms, optimal total) of scipy on the float64 copy of cost32."""
    c = cost32.astype(np.float64)
    c0 = time.thread_time_ns()
    t0 = time.perf_counter_ns()
    rows, cols = linear_sum_assignment(c)
    t1 = time.perf_counter_ns()
    c1 = time.thread_time_ns()
    return (t1 - t0) * 1e-6, (c1 - c0) * 1e-6, float(c[rows, cols].sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bench", default=str(ROOT / "build" / "bench" / "moreflow-bench"))
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--sizes", default="256,512,1024")
    ap.add_argument("--seed", type=int, default=20240601)
    ap.add_argument("--clock", choices=["cpu", "wall"], default="cpu",
                    help="cpu (default): thread CPU time of the solve, robust on a shared machine; "
                         "wall: elapsed time (both are printed)")
    args = ap.parse_args()
    if args.repeats < 5:
        sys.exit("hungarian_scipy: use at least 5 repeats")
    ours = Ours(args.bench)
    sizes = [int(s) for s in args.sizes.split(",")]
    failed = False
    for ci, kind in enumerate(["uniform", "sqeuclid6", "sqeuclid12"]):
        for n in sizes:
            rng = np.random.default_rng([args.seed, ci, n])
            times = {"ours": [], "scipy": [], "ours_wall": [], "scipy_wall": []}
            for rep in range(args.repeats + 1):  # rep 0: warm-up
                cost = make_instance(kind, n, rng)
                if rep % 2 == 0:
                    o = ours.solve(cost)
                    s_wall, s_cpu, s_cost = scipy_solve(cost)
                else:
                    s_wall, s_cpu, s_cost = scipy_solve(cost)
                    o = ours.solve(cost)
                rel = abs(o["cost"] - s_cost) / max(abs(s_cost), 1e-300)
                if not o["ok"] or rel > 1e-5:
                    print(f"hungarian_scipy: {kind}-{n} repeat {rep}: ours {o['cost']!r} (certificate "
                          f"{'ok' if o['ok'] else 'FAILS'}) vs scipy {s_cost!r}, rel {rel:.3g}", file=sys.stderr)
                    failed = True
                if rep > 0:
                    times["ours"].append(o["cpu_ms"] if args.clock == "cpu" else o["ms"])
                    times["scipy"].append(s_cpu if args.clock == "cpu" else s_wall)
                    times["ours_wall"].append(o["ms"])
                    times["scipy_wall"].append(s_wall)
            med = {k: float(np.median(v)) for k, v in times.items()}
            print(json.dumps({"suite": "hungarian", "case": f"{kind}-{n}", "ours_ms": round(med["ours"], 4),
                              "scipy_ms": round(med["scipy"], 4), "speedup": round(med["scipy"] / med["ours"], 3),
                              "clock": args.clock, "ours_wall_ms": round(med["ours_wall"], 4),
                              "scipy_wall_ms": round(med["scipy_wall"], 4), "repeats": args.repeats}), flush=True)
    ours.close()
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
