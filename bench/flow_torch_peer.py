#!/usr/bin/python3
"""PyTorch peer of `moreflow-bench flow-train`: the same codebook-flow transformer step (token,
time, condition and direction embeddings; post-norm nn.TransformerEncoderLayer stack with GELU and
dropout; both heads; L_FM cross-entropy of the forward and reverse halves; backward; gradient
clipping at 1.0; AdamW), at the same config and batch, timed alternately with ours.

    /usr/bin/python3 bench/flow_torch_peer.py --config cpu --threads 2 [--rounds 3] [--bench build/bench/moreflow-bench]

Each round runs `moreflow-bench flow-train --json` and then a PyTorch worker (this script with
--worker) in separate processes (own peak RSS each). The torch worker gets its best set-up:
OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE removed from its environment, torch.set_num_threads(threads).
Ours additionally draws the batch and runs the coupling inside its step (the torch step does not).
Prints one JSON line per thread count:
  {"suite":"flow-train","config":…,"threads":…,"ours_ms":…,"torch_ms":…,"speedup":…,
   "ours_peak_rss_mb":…,"torch_peak_rss_mb":…}
"""
import argparse
import json
import math
import os
import pathlib
import resource
import statistics
import subprocess
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent


def load_config(name):
    path = ROOT / "assets" / "configs" / f"flow-{name}.json" if not name.endswith(".json") else pathlib.Path(name)
    cfg = json.loads(path.read_text())
    return cfg["arch"], cfg["train"]


def worker(args):
    import torch
    import torch.nn as nn
    import torch.nn.functional as F

    torch.set_num_threads(args.threads)
    arch, train = load_config(args.config)
    d, layers, heads, dff, p = arch["d_model"], arch["layers"], arch["heads"], arch["d_ff"], arch["dropout"]
    B = args.batch or train["batch"]
    L, V, C, MD = 8, 512, 2, 6  # as the bench's synthetic data: 512 codes per side, {null, 6-D feature}

    class Flow(nn.Module):
        def __init__(self):
            super().__init__()
            self.tok = nn.Embedding(2 * V, d)
            self.time = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
            self.cond = nn.Sequential(nn.Linear(C + MD, d), nn.SiLU(), nn.Linear(d, d))
            self.null = nn.Parameter(torch.randn(d) * 0.02)
            self.dir = nn.Embedding(2, d)
            self.enc = nn.ModuleList([nn.TransformerEncoderLayer(d, heads, dff, p, activation="gelu", batch_first=True)
                                      for _ in range(layers)])
            self.head_t, self.head_s = nn.Linear(d, V), nn.Linear(d, V)
            pos = torch.arange(L).float()[:, None] * torch.pow(10000.0, -torch.arange(0, d, 2).float() / d)[None]
            self.register_buffer("pos", torch.stack([pos.sin(), pos.cos()], -1).reshape(L, d))

        def temb(self, q):
            a = 1000 * q[:, None] * torch.pow(10000.0, -torch.arange(0, d, 2).float() / d)[None]
            return torch.stack([a.sin(), a.cos()], -1).reshape(q.shape[0], d)

        def forward(self, tokens, q, cond, null_mask, direction):
            e_cond = self.cond(cond) * (1 - null_mask) + null_mask * self.null
            h = self.tok(tokens) + self.pos + (self.time(self.temb(q)) + e_cond + self.dir(direction))[:, None]
            for layer in self.enc:
                h = layer(h)
            return h

    model = Flow()
    model.train()
    decay = [p_ for n, p_ in model.named_parameters() if p_.dim() >= 2 and "norm" not in n]
    no_decay = [p_ for n, p_ in model.named_parameters() if not (p_.dim() >= 2 and "norm" not in n)]
    opt = torch.optim.AdamW([{"params": decay}, {"params": no_decay, "weight_decay": 0.0}], lr=train["lr"],
                            betas=(train["beta1"], train["beta2"]), weight_decay=train["weight_decay"])
    g = torch.Generator().manual_seed(1)
    R = 2 * B
    tokens = torch.randint(0, 2 * V, (R, L), generator=g)
    q = torch.rand(R, generator=g)
    cond = torch.rand(R, C + MD, generator=g)
    null_mask = (torch.rand(R, 1, generator=g) < 0.1).float()
    direction = torch.cat([torch.zeros(B, dtype=torch.long), torch.ones(B, dtype=torch.long)])
    tgt_f = torch.randint(0, V, (B * L,), generator=g)
    tgt_r = torch.randint(0, V, (B * L,), generator=g)

    def step():
        h = model(tokens, q, cond, null_mask, direction)
        loss = F.cross_entropy(model.head_t(h[:B]).reshape(B * L, V), tgt_f) + \
            F.cross_entropy(model.head_s(h[B:]).reshape(B * L, V), tgt_r)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), train.get("grad_clip", 1.0))
        opt.step()
        return loss.item()

    first = step()
    for _ in range(3):
        last = step()
    assert math.isfinite(last) and last < first, (first, last)
    ms = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        step()
        ms.append((time.perf_counter() - t0) * 1e3)
    print(json.dumps({"torch_ms": statistics.median(ms), "torch_min_ms": min(ms),
                      "torch_peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                      "torch": torch.__version__, "torch_threads": torch.get_num_threads()}))


def find_bench(explicit):
    if explicit:
        return explicit
    for d in sorted(ROOT.glob("build*/bench/moreflow-bench")):
        return str(d)
    sys.exit("flow_torch_peer.py: no moreflow-bench found; pass --bench")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="cpu")
    p.add_argument("--threads", default="2", help="comma-separated thread counts")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--batch", type=int, default=0)
    p.add_argument("--bench", default="")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        args.threads = int(args.threads)
        return worker(args)
    bench = find_bench(args.bench)
    for threads in [int(t) for t in args.threads.split(",")]:
        ours, theirs, ours_rss, their_rss = [], [], [], []
        for _ in range(args.rounds):
            cmd = [bench, "flow-train", "--json", "--threads", str(threads), "--repeats", str(args.repeats),
                   "--config", args.config]
            if args.batch:
                cmd += ["--batch", str(args.batch)]
            line = [l for l in subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()
                    if l.startswith("{")][-1]
            o = json.loads(line)
            ours.append(o["ours_ms"])
            ours_rss.append(o["peak_rss_mb"])
            env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")}
            env["OMP_NUM_THREADS"] = str(threads)
            wcmd = [sys.executable, __file__, "--worker", "--threads", str(threads), "--config", args.config,
                    "--repeats", str(args.repeats), "--batch", str(args.batch or o["batch"])]
            t = json.loads(subprocess.run(wcmd, check=True, capture_output=True, text=True, env=env).stdout.splitlines()[-1])
            theirs.append(t["torch_ms"])
            their_rss.append(t["torch_peak_rss_mb"])
        om, tm = statistics.median(ours), statistics.median(theirs)
        print(json.dumps({"suite": "flow-train", "config": args.config, "threads": threads, "batch": o["batch"],
                          "ours_ms": round(om, 3), "torch_ms": round(tm, 3), "speedup": round(tm / om, 3),
                          "ours_peak_rss_mb": max(ours_rss), "torch_peak_rss_mb": max(their_rss),
                          "torch": t["torch"]}), flush=True)


if __name__ == "__main__":
    main()
