"""Train the thermal appearance embedder `uavemb_ir` on tracklets of ir-drone train; export ONNX.

Identities are (video, object id); a batch holds P identities x K crops of each, from frames
of the tracklet far apart, and half of its identities come from videos with several objects
(flocks of birds, two drones), whose look-alike neighbours are the negatives a tracker meets.
Loss: supervised contrastive (Khosla et al., NeurIPS 2020) on L2-normalised vectors. Crops are
jittered in scale and position inside the cached, wider crops, flipped, and given gain, offset,
noise and blur.

The network standardises each crop (zero mean, unit std) itself, so the run-time input is the
grey crop / 255 and thermal gain differences between scenes do not matter.

    OMP_NUM_THREADS=1 python3 embedder/train.py --steps 6000 --ckpt checkpoints/uavemb_ir.pt
    python3 embedder/train.py --ckpt checkpoints/uavemb_ir.pt --export ../models/uavemb_ir.onnx

Resumable: the checkpoint holds weights, EMA weights, optimiser, step, the sampler's RNG state
and the loss curve; run the same command again to continue (`--minutes N` ends a sitting).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import crops as C

DIM = 32


class Embedder(nn.Module):
    """~1.4 M multiply-adds per 32x32 crop: ten targets cost well under a millisecond."""

    def __init__(self, dim: int = DIM):
        super().__init__()

        def block(cin, cout, stride):
            return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False),
                                 nn.BatchNorm2d(cout), nn.ReLU(inplace=True))

        self.features = nn.Sequential(block(1, 8, 1), block(8, 16, 2), block(16, 16, 1),
                                      block(16, 32, 2), block(32, 64, 2))
        self.head = nn.Linear(64, dim)

    def forward(self, x):
        mean = x.mean(dim=(2, 3), keepdim=True)
        std = (x - mean).pow(2).mean(dim=(2, 3), keepdim=True).sqrt()
        x = (x - mean) / (std + 0.02)
        x = self.features(x).mean(dim=(2, 3))
        return F.normalize(self.head(x), dim=1)


def supcon(z: torch.Tensor, labels: torch.Tensor, tau: float = 0.1) -> torch.Tensor:
    sim = z @ z.t() / tau
    n = z.shape[0]
    eye = torch.eye(n, dtype=torch.bool)
    sim = sim.masked_fill(eye, -1e9)
    pos = (labels[:, None] == labels[None, :]) & ~eye
    log_prob = sim - torch.logsumexp(sim, dim=1, keepdim=True)
    return -(log_prob * pos).sum(1).div(pos.sum(1).clamp(min=1)).mean()


class Sampler:
    def __init__(self, ident, video, frame, p, k, seed):
        self.rng = np.random.default_rng(seed)
        self.p, self.k = p, k
        self.by_ident = [np.flatnonzero(ident == i) for i in range(ident.max() + 1)]
        self.by_ident = [ix[np.argsort(frame[ix])] for ix in self.by_ident]
        vid_of = np.array([video[ix[0]] for ix in self.by_ident])
        self.multi = [np.flatnonzero(vid_of == v) for v in np.unique(vid_of)
                      if (vid_of == v).sum() > 1]
        self.usable = np.array([len(ix) >= self.k for ix in self.by_ident])

    def batch(self):
        chosen: list[int] = []
        while len(chosen) < self.p // 2 and self.multi:
            group = self.multi[self.rng.integers(len(self.multi))]
            chosen += [int(i) for i in self.rng.permutation(group) if self.usable[i]][: self.p // 2 - len(chosen)]
        pool = np.flatnonzero(self.usable)
        while len(chosen) < self.p:
            i = int(pool[self.rng.integers(len(pool))])
            if i not in chosen:
                chosen.append(i)
        rows, labels = [], []
        for i in chosen:
            ix = self.by_ident[i]
            # K frames spread over the tracklet: one per K-th of it, at random within.
            edges = np.linspace(0, len(ix), self.k + 1).astype(int)
            for a, b in zip(edges[:-1], edges[1:]):
                rows.append(ix[self.rng.integers(a, max(b, a + 1))])
                labels.append(i)
        return np.array(rows), np.array(labels)


def augment(x: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """x: uint8-valued float [N, 1, 48, 48] cached crops -> [N, 1, 32, 32] jittered views."""
    n = x.shape[0]
    u = lambda lo, hi: lo + (hi - lo) * torch.rand(n, generator=gen)  # noqa: E731
    scale = u(0.85, 1.15) / C.TRAIN_CONTEXT
    flip = torch.where(torch.rand(n, generator=gen) < 0.5, -1.0, 1.0)
    theta = torch.zeros(n, 2, 3)
    theta[:, 0, 0] = scale * flip
    theta[:, 1, 1] = scale
    theta[:, 0, 2] = u(-0.08, 0.08)
    theta[:, 1, 2] = u(-0.08, 0.08)
    grid = F.affine_grid(theta, (n, 1, C.SIZE, C.SIZE), align_corners=False)
    y = F.grid_sample(x / 255.0, grid, mode="bilinear", padding_mode="border", align_corners=False)
    y = y * u(0.7, 1.3)[:, None, None, None] + u(-0.1, 0.1)[:, None, None, None]
    blur = torch.rand(n, generator=gen) < 0.2
    if blur.any():
        y[blur] = F.avg_pool2d(y[blur], 3, 1, 1, count_include_pad=False)
    return y + torch.randn(y.shape, generator=gen) * u(0.0, 0.03)[:, None, None, None]


def export(model: nn.Module, path: Path):
    model.eval()
    dummy = torch.rand(4, 1, C.SIZE, C.SIZE)
    torch.onnx.export(model, (dummy,), str(path), input_names=["crops"],
                      output_names=["embeddings"], opset_version=17,
                      dynamic_axes={"crops": {0: "n"}, "embeddings": {0: "n"}}, dynamo=False)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--p", type=int, default=32)
    ap.add_argument("--k", type=int, default=4)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--minutes", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--export", help="write the EMA model as ONNX here and exit")
    a = ap.parse_args()
    torch.manual_seed(a.seed)
    model, ema = Embedder(), Embedder()
    ema.load_state_dict(model.state_dict())
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=5e-4)
    d = np.load(C.cache_path("train"))
    sampler = Sampler(d["ident"], d["video"], d["frame"], a.p, a.k, a.seed)
    gen = torch.Generator().manual_seed(a.seed)
    state = {"step": 0, "curve": [], "seconds": 0.0}
    ckpt = Path(a.ckpt)
    if ckpt.exists():
        s = torch.load(ckpt, weights_only=False)
        model.load_state_dict(s["model"])
        ema.load_state_dict(s["ema"])
        opt.load_state_dict(s["opt"])
        sampler.rng.bit_generator.state = s["sampler_rng"]
        gen.set_state(s["torch_rng"])
        state = s["state"]
        print(f"resumed at step {state['step']}")
    if a.export:
        export(ema, Path(a.export))
        print(f"exported {a.export} (step {state['step']})")
        return
    crops = torch.from_numpy(d["crops"]).float()[:, None]
    warm = 300
    t0 = time.time()
    running = []
    while state["step"] < a.steps:
        step = state["step"]
        lr = a.lr * min(1.0, (step + 1) / warm) * 0.5 * (1 + math.cos(math.pi * step / a.steps))
        for g in opt.param_groups:
            g["lr"] = lr
        rows, labels = sampler.batch()
        model.train()
        z = model(augment(crops[rows], gen))
        loss = supcon(z, torch.from_numpy(labels))
        opt.zero_grad()
        loss.backward()
        opt.step()
        with torch.no_grad():
            for pe, pm in zip(ema.state_dict().values(), model.state_dict().values()):
                if pe.dtype.is_floating_point:
                    pe.mul_(0.998).add_(pm, alpha=0.002)
                else:
                    pe.copy_(pm)
        running.append(loss.item())
        state["step"] += 1
        if state["step"] % 100 == 0 or state["step"] == a.steps:
            state["curve"].append([state["step"], state["step"] * len(rows), float(np.mean(running))])
            print(f"step {state['step']} crops {state['step'] * len(rows)} loss {np.mean(running):.4f} "
                  f"lr {lr:.2e} {time.time() - t0:.0f}s", flush=True)
            running = []
        done = a.minutes and time.time() - t0 > 60 * a.minutes
        if state["step"] % 500 == 0 or state["step"] == a.steps or done:
            state["seconds"] += time.time() - t0
            t0 = time.time()
            torch.save({"model": model.state_dict(), "ema": ema.state_dict(), "opt": opt.state_dict(),
                        "sampler_rng": sampler.rng.bit_generator.state, "torch_rng": gen.get_state(),
                        "state": state, "args": vars(a)}, ckpt)
        if done:
            break
    print(json.dumps({"step": state["step"], "seconds": round(state["seconds"])}))


if __name__ == "__main__":
    main()
