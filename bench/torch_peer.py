"""What the PyTorch peers of `moreflow-bench` suites (flow_torch_peer.py, vq_torch_peer.py) share:
the driver (its arguments, finding the bench binary, rounds of ours then the torch worker, each in
its own process so each has its own peak RSS and environment) and the worker's timing of its
training step. Not a script of its own: the peers import it from this folder.
"""
import argparse
import json
import os
import pathlib
import resource
import statistics
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent


def config_json(prefix, name):
    """assets/configs/<prefix>-<name>.json, or the file `name` when it ends in .json, parsed."""
    path = ROOT / "assets" / "configs" / f"{prefix}-{name}.json" if not name.endswith(".json") else pathlib.Path(name)
    return json.loads(path.read_text())


def driver_parser(doc):
    """The arguments every peer takes; a peer adds its own after these."""
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="cpu")
    p.add_argument("--threads", default="2", help="comma-separated thread counts")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--batch", type=int, default=0)
    p.add_argument("--bench", default="")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    return p


def find_bench(explicit, script):
    if explicit:
        return explicit
    for d in sorted(ROOT.glob("build*/bench/moreflow-bench")):
        return str(d)
    sys.exit(f"{script}: no moreflow-bench found; pass --bench")


def run_ours(bench, suite, threads, repeats, args):
    """`moreflow-bench SUITE --json` with `args` after the common ones; its last JSON line."""
    cmd = [bench, suite, "--json", "--threads", str(threads), "--repeats", str(repeats)] + args
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads([l for l in out.splitlines() if l.startswith("{")][-1])


# The tuned PyTorch set-up of issue #16, chosen per process: OpenBLAS's OpenMP build (Debian
# libopenblas0-openmp, one OpenMP pool shared with ATen's instead of a second pthread pool),
# ATen's AVX-512 kernels, tcmalloc (libtcmalloc-minimal4) preloaded. Each part is used only if
# its package is installed; tuned_setup() says which were.
OPENBLAS_OPENMP_DIR = "/usr/lib/x86_64-linux-gnu/openblas-openmp"
TCMALLOC = "/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4"


def tuned_setup():
    return {"openblas_openmp": os.path.isdir(OPENBLAS_OPENMP_DIR), "tcmalloc": os.path.exists(TCMALLOC),
            "aten_avx512": True}


def run_torch_worker(script, threads, args):
    """`script --worker` with its best set-up: OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE removed from
    its environment (OpenBLAS picks its native kernel), OMP_NUM_THREADS = threads, and the tuned
    set-up above; its JSON line."""
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")}
    env["OMP_NUM_THREADS"] = str(threads)
    env["ATEN_CPU_CAPABILITY"] = "avx512"
    if os.path.isdir(OPENBLAS_OPENMP_DIR):
        env["LD_LIBRARY_PATH"] = OPENBLAS_OPENMP_DIR + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    if os.path.exists(TCMALLOC):
        env["LD_PRELOAD"] = TCMALLOC + (" " + env["LD_PRELOAD"] if env.get("LD_PRELOAD") else "")
    wcmd = [sys.executable, script, "--worker", "--threads", str(threads)] + args
    return json.loads(subprocess.run(wcmd, check=True, capture_output=True, text=True, env=env).stdout.splitlines()[-1])


def drive(args, script, suite, worker, ours_args, worker_args, summary):
    """A peer's main: with --worker, worker(args) (in the worker process). Else for each thread count
    of --threads, args.rounds rounds of ours (`moreflow-bench SUITE` with ours_args(the previous
    round's result, None at first)) then the torch worker (`script --worker` with worker_args(ours'
    result)), and one JSON line: summary(threads, last ours, last torch, measured), measured holding
    the medians over the rounds (ours_ms, torch_ms, speedup) and the peak RSS of both."""
    if args.worker:
        args.threads = int(args.threads)
        return worker(args)
    bench = find_bench(args.bench, os.path.basename(script))
    for threads in [int(t) for t in args.threads.split(",")]:
        ours, theirs, ours_rss, their_rss = [], [], [], []
        o = None
        for _ in range(args.rounds):
            o = run_ours(bench, suite, threads, args.repeats, ours_args(o))
            ours.append(o["ours_ms"])
            ours_rss.append(o["peak_rss_mb"])
            t = run_torch_worker(script, threads, worker_args(o))
            theirs.append(t["torch_ms"])
            their_rss.append(t["torch_peak_rss_mb"])
        om, tm = statistics.median(ours), statistics.median(theirs)
        print(json.dumps(summary(threads, o, t, {"ours_ms": round(om, 3), "torch_ms": round(tm, 3),
                                                 "speedup": round(tm / om, 3), "ours_peak_rss_mb": max(ours_rss),
                                                 "torch_peak_rss_mb": max(their_rss),
                                                 "torch_setup": tuned_setup(), "load": os.getloadavg()[0]})), flush=True)


def time_steps(step, repeats):
    """Milliseconds of each of `repeats` calls of `step`."""
    ms = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        step()
        ms.append((time.perf_counter() - t0) * 1e3)
    return ms


def print_worker_result(torch, ms, extra=None):
    """The worker's JSON line: median and minimum step time, peak RSS, torch version, `extra`, threads."""
    print(json.dumps({"torch_ms": statistics.median(ms), "torch_min_ms": min(ms),
                      "torch_peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                      "torch": torch.__version__, **(extra or {}), "torch_threads": torch.get_num_threads()}))
