#!/usr/bin/python3
"""PyTorch peer of `moreflow-bench vq-train`: the same VQ-VAE (T2M-GPT's layout: encoder, EMA-reset
quantizer, decoder), batch, input width and optimizer (AdamW), timed alternately with ours.

    /usr/bin/python3 bench/vq_torch_peer.py --config cpu --threads 2 [--rounds 3] [--bench build/bench/moreflow-bench]

Each round runs `moreflow-bench vq-train --json` and then a PyTorch worker (this script with
--worker) in separate processes, so each gets its own peak-RSS figure and environment. The torch
worker gets its best set-up: OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE are removed from its
environment (OpenBLAS picks its native kernel), torch.set_num_threads(threads), and convolutions
go wherever PyTorch sends them (mkldnn/oneDNN when torch.backends.mkldnn is available).
Both processes inherit the rest of the environment: on a machine shared with other jobs set
OMP_WAIT_POLICY=PASSIVE (libgomp's default spin-waiting slows both sides several-fold when the
cores are oversubscribed); docs/vq.md has the measured table.
Prints one JSON line per thread count:
  {"suite":"vq-train","config":…,"threads":…,"ours_ms":…,"torch_ms":…,"speedup":…,
   "ours_peak_rss_mb":…,"torch_peak_rss_mb":…}
(medians over rounds of the per-process medians).
"""
from torch_peer import config_json, drive, driver_parser, print_worker_result, time_steps


def load_config(name, character):
    cfg = config_json("vq", name)
    arch = dict(cfg["arch"])
    for o in cfg.get("overrides", []):
        if character in o.get("characters", []):
            arch.update(o.get("arch", {}))
    return arch, cfg["train"]


def worker(args):
    import torch
    import torch.nn as nn
    import torch.nn.functional as F

    torch.set_num_threads(args.threads)
    arch, train = load_config(args.config, args.character)
    D, K, C, W = args.input_dim, arch["nb_code"], arch["code_dim"], arch["width"]
    depth, down_t, s, growth = arch["depth"], arch["down_t"], arch["stride_t"], arch.get("dilation_growth", 3)
    B, T = args.batch or train["batch"], train["window"]

    class ResBlock(nn.Module):
        def __init__(self, d):
            super().__init__()
            self.conv1 = nn.Conv1d(W, W, 3, 1, d, d)
            self.conv2 = nn.Conv1d(W, W, 1, 1, 0)

        def forward(self, x):
            return x + self.conv2(F.relu(self.conv1(F.relu(x))))

    def res1d():
        return nn.Sequential(*[ResBlock(growth ** i) for i in range(depth)][::-1])

    enc = [nn.Conv1d(D, W, 3, 1, 1), nn.ReLU()]
    for _ in range(down_t):
        enc.append(nn.Sequential(nn.Conv1d(W, W, 2 * s, s, s // 2), res1d()))
    enc.append(nn.Conv1d(W, C, 3, 1, 1))
    dec = [nn.Conv1d(C, W, 3, 1, 1), nn.ReLU()]
    for _ in range(down_t):
        dec.append(nn.Sequential(res1d(), nn.Upsample(scale_factor=2, mode="nearest"), nn.Conv1d(W, W, 3, 1, 1)))
    dec += [nn.Conv1d(W, W, 3, 1, 1), nn.ReLU(), nn.Conv1d(W, D, 3, 1, 1)]
    encoder, decoder = nn.Sequential(*enc), nn.Sequential(*dec)

    class Quantizer(nn.Module):  # T2M-GPT's QuantizeEMAReset, training path
        def __init__(self):
            super().__init__()
            self.register_buffer("codebook", torch.zeros(K, C))
            self.init, self.mu = False, train.get("ema_mu", 0.99)

        def tile(self, x):
            if x.shape[0] < K:
                r = (K + x.shape[0] - 1) // x.shape[0]
                out = x.repeat(r, 1)
                return out + torch.randn_like(out) * (0.01 / C ** 0.5)
            return x

        @torch.no_grad()
        def update(self, x, idx):
            onehot = torch.zeros(K, x.shape[0])
            onehot.scatter_(0, idx.view(1, -1), 1)
            code_sum, code_count = onehot @ x, onehot.sum(-1)
            rand = self.tile(x)[:K]
            self.code_sum = self.mu * self.code_sum + (1 - self.mu) * code_sum
            self.code_count = self.mu * self.code_count + (1 - self.mu) * code_count
            usage = (self.code_count.view(K, 1) >= 1.0).float()
            self.codebook = usage * (self.code_sum / self.code_count.view(K, 1)) + (1 - usage) * rand

        def forward(self, z):
            n, c, t = z.shape
            x = z.permute(0, 2, 1).reshape(-1, c)
            if not self.init:
                with torch.no_grad():
                    self.codebook = self.tile(x.detach())[:K]
                    self.code_sum, self.code_count, self.init = self.codebook.clone(), torch.ones(K), True
            with torch.no_grad():
                kw = self.codebook.t()
                dist = (x ** 2).sum(-1, keepdim=True) - 2 * x @ kw + (kw ** 2).sum(0, keepdim=True)
                idx = dist.argmin(-1)
                xd = self.codebook[idx]
            self.update(x.detach(), idx)
            commit = F.mse_loss(x, xd)
            xd = x + (xd - x).detach()
            return xd.view(n, t, c).permute(0, 2, 1).contiguous(), commit

    quant = Quantizer()
    params = list(encoder.parameters()) + list(decoder.parameters())
    opt = torch.optim.AdamW(params, lr=train["lr"], betas=(train["beta1"], train["beta2"]),
                            weight_decay=train.get("weight_decay", 0.0))
    g = torch.Generator().manual_seed(1)
    x = torch.rand(B, D, T, generator=g) * 2 - 1
    beta = train.get("commit_beta", 0.02)

    def step():
        q, commit = quant(encoder(x))
        y = decoder(q)
        loss = F.smooth_l1_loss(y, x) + beta * commit
        opt.zero_grad()
        loss.backward()
        opt.step()
        return loss.item()

    first = step()
    for _ in range(3):
        last = step()
    assert last < first, (first, last)
    step()
    print_worker_result(torch, time_steps(step, args.repeats),
                        {"mkldnn": bool(torch.backends.mkldnn.is_available())})


def main():
    p = driver_parser(__doc__)
    p.add_argument("--character", default="human")
    p.add_argument("--input-dim", type=int, default=0)
    args = p.parse_args()

    def ours_args(prev):  # the first round's input width: --input-dim (0: the bench's); later ones: the bench's
        input_dim = prev["input_dim"] if prev else args.input_dim
        return (["--config", args.config, "--character", args.character] +
                (["--batch", str(args.batch)] if args.batch else []) +
                (["--input-dim", str(input_dim)] if input_dim else []))

    drive(args, __file__, "vq-train", worker, ours_args,
          worker_args=lambda o: ["--config", args.config, "--character", args.character,
                                 "--input-dim", str(o["input_dim"]), "--repeats", str(args.repeats),
                                 "--batch", str(args.batch or o["batch"])],
          summary=lambda threads, o, t, measured: {"suite": "vq-train", "config": args.config, "threads": threads,
                                                   "batch": o["batch"], "input_dim": o["input_dim"], **measured,
                                                   "torch": t["torch"], "mkldnn": t["mkldnn"], "rounds": args.rounds})


if __name__ == "__main__":
    main()
