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
import math

from torch_peer import config_json, drive, driver_parser, print_worker_result, time_steps


def load_config(name):
    cfg = config_json("flow", name)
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
    print_worker_result(torch, time_steps(step, args.repeats))


def main():
    args = driver_parser(__doc__).parse_args()
    drive(args, __file__, "flow-train", worker,
          ours_args=lambda prev: ["--config", args.config] + (["--batch", str(args.batch)] if args.batch else []),
          worker_args=lambda o: ["--config", args.config, "--repeats", str(args.repeats),
                                 "--batch", str(args.batch or o["batch"])],
          summary=lambda threads, o, t, measured: {"suite": "flow-train", "config": args.config, "threads": threads,
                                                   "batch": o["batch"], **measured, "torch": t["torch"]})


if __name__ == "__main__":
    main()
