"""Train UAVDet-IR on the train split, resumably (step-based schedule, full checkpoints).

    .venv/bin/python train.py --steps 12000 --ckpt checkpoints/v2.pt            # start or resume
    .venv/bin/python train.py --steps 12000 --ckpt checkpoints/v2.pt --minutes 60  # stop after 60 min

The learning rate follows warm-up then cosine over `--steps`, so a run split over several sittings
(or machines) follows the same schedule as one run. The checkpoint holds the weights, the EMA
weights, the optimiser state, the step, the data-order RNG state and the loss curve; it is written
every `--save-min` minutes and at the end, so an interrupted run loses at most that much. EMA
snapshots every `--snapshot-every` steps (runs/<name>/snap_<step>.pt) give the learning curve.

Sampling: half the crops come from drone videos and half from bird/airplane/helicopter videos
(equal per class), so the hard negatives are seen as often as the drones. Each crop is a temporal
stack [t, t-g, t-2g] (g = 1, sometimes 2 for lower frame rates), aligned by the cached
phase-correlation shifts with p = `--p-aligned`, and a still image [t, t, t] with p = `--p-still`.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np
import torch

from data import CLASSES, DATASETS, DEFAULT_DATASET, HISTORY, FrameSet, augment
from loss import focal_loss, giou_loss, make_targets
from model import ARCHS, build, n_params

DRONE_SHARE = 0.5  # of the crops drawn from drone videos; the rest split equally by other class


def held_out_videos(fs: FrameSet, fold: str) -> list[str]:
    """Videos a cross-validation fold "K/N" leaves out: within each class, every N-th video from
    the K-th, so a model trained without them can detect on them as on unseen videos."""
    if not fold:
        return []
    k, n = map(int, fold.split("/"))
    per_class: dict[str, list[str]] = {}
    for name, cls, _, _ in fs.videos:
        per_class.setdefault(cls, []).append(name)
    return sorted(v for names in per_class.values() for i, v in enumerate(sorted(names)) if i % n == k)


def sampling_weights(fs: FrameSet, held_out: list[str] = ()) -> np.ndarray:
    cls = np.array(fs.video_class)
    keep = np.ones(len(fs), bool)
    for name, _, start, m in fs.videos:
        if name in held_out:
            keep[start : start + m] = False
    w = np.zeros(len(fs))
    others = [c for c in np.unique(cls) if c != "DRONE"]
    for c in np.unique(cls):
        m = (cls == c) & keep
        share = DRONE_SHARE if c == "DRONE" else (1 - DRONE_SHARE) / len(others)
        w[m] = share / m.sum()
    return w / w.sum()


def hard_negatives(fs: FrameSet, path: Path, held_out: list[str]) -> list[tuple[int, list[float]]]:
    """(frame index, box) of mine_negatives.py's list, outside the held-out videos."""
    start = {name: (s, m) for name, _, s, m in fs.videos if name not in held_out}
    out = []
    for h in json.loads(path.read_text()):
        s, m = start.get(h["video"], (0, -1))
        if h["t"] < m:
            out.append((s + h["t"], h["box"]))
    return out


def batch(fs: FrameSet, idx, w, h, rng, nc, p_aligned, p_still, focus=None, smooth_sigma=0.0):
    import cv2

    imgs, heats, boxes, wts, negs = [], [], [], [], []
    for k, i in enumerate(idx):
        gap = 2 if rng.random() < 0.2 else 1
        still = rng.random() < p_still
        stack = fs.stack(int(i), gap=gap, aligned=rng.random() < p_aligned, still=still)
        im, b = augment(stack, fs.boxes[i], w, h, rng, focus=None if focus is None else focus[k])
        if still and not fs.colour:  # a still image's history is exact copies, noise included
            im[..., 1:] = im[..., :1]
        if smooth_sigma:  # what the card's input.smooth_sigma does before the model
            im = cv2.GaussianBlur(im, (0, 0), smooth_sigma, borderType=cv2.BORDER_REPLICATE)
        ht, tb, wt, ng = make_targets(b, nc, h, w)
        imgs.append(im)
        heats.append(ht)
        boxes.append(tb)
        wts.append(wt)
        negs.append(ng)
    x = torch.from_numpy(np.stack(imgs)).permute(0, 3, 1, 2).float().div_(255.0)
    return (x, torch.from_numpy(np.stack(heats)), torch.from_numpy(np.stack(boxes)),
            torch.from_numpy(np.stack(wts)), torch.from_numpy(np.stack(negs)))


def lr_at(step, total, base, warm=0.03):
    frac = step / total
    if frac < warm:
        return base * frac / warm
    return base * (0.5 * (1 + math.cos(math.pi * (frac - warm) / (1 - warm))) * 0.95 + 0.05)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=DEFAULT_DATASET, choices=sorted(DATASETS),
                    help="dataset under ../shared/data (one sensor per run: the two share flights)")
    ap.add_argument("--arch", default="v2", choices=sorted(ARCHS), help="network widths/depths (model.ARCHS)")
    ap.add_argument("--steps", type=int, required=True, help="length of the schedule, in steps")
    ap.add_argument("--ckpt", type=Path, required=True, help="checkpoint to resume from and write")
    ap.add_argument("--minutes", type=float, default=0, help="stop (resumably) after this long; 0 = run to the end")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--crop", default="256x192", help="training crop WxH (multiples of 32)")
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--wd", type=float, default=5e-4)
    ap.add_argument("--box-weight", type=float, default=5.0)
    ap.add_argument("--p-aligned", type=float, default=0.5)
    ap.add_argument("--p-still", type=float, default=0.15)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save-min", type=float, default=5)
    ap.add_argument("--snapshot-every", type=int, default=1000)
    ap.add_argument("--runs", type=Path, default=Path("runs"))
    ap.add_argument("--fold", default="", help="K/N: leave out every N-th train video of each class "
                    "from the K-th (cross-validation: detections on them tune the tracker)")
    ap.add_argument("--hard", type=Path, help="mine_negatives.py JSON: hard negatives to centre crops on")
    ap.add_argument("--p-hard", type=float, default=0.0, help="share of crops centred on a hard negative")
    ap.add_argument("--smooth-sigma", type=float, default=0.0,
                    help="Gaussian smoothing of every crop, last (the card's input.smooth_sigma)")
    ap.add_argument("--init", type=Path, help="start a new schedule (fresh optimiser, step 0) from this "
                    "checkpoint's EMA weights; ignored once --ckpt exists (then the run resumes)")
    a = ap.parse_args()

    torch.set_num_threads(a.threads)
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:
        pass
    cw, ch = map(int, a.crop.split("x"))
    fs = FrameSet("train", a.data)  # train split only; val is never read here
    held_out = held_out_videos(fs, a.fold)
    weights = sampling_weights(fs, held_out)
    hard = hard_negatives(fs, a.hard, held_out) if a.hard and a.p_hard > 0 else []
    nc = len(CLASSES)
    net = build(a.arch, nc)
    ema = copy.deepcopy(net).eval()
    for p in ema.parameters():
        p.requires_grad_(False)
    decay = [p for n, p in net.named_parameters() if p.ndim > 1]
    no_decay = [p for n, p in net.named_parameters() if p.ndim <= 1]
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": a.wd}, {"params": no_decay, "weight_decay": 0}],
                            lr=a.lr, betas=(0.9, 0.99))
    rng = np.random.default_rng(a.seed)
    torch.manual_seed(a.seed)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    state = {"step": 0, "images": 0, "wall_s": 0.0, "curve": [], "sittings": [], "held_out": held_out}
    if a.ckpt.exists():
        ck = torch.load(a.ckpt, map_location="cpu", weights_only=False)
        was = (ck["arch"].get("name", "v2"), ck["arch"].get("dataset", DEFAULT_DATASET))
        if was != (a.arch, a.data):
            sys.exit(f"{a.ckpt} is a {was[0]} checkpoint on {was[1]}; resume it with --arch {was[0]} --data {was[1]}")
        net.load_state_dict(ck["model"])
        ema.load_state_dict(ck["ema"])
        opt.load_state_dict(ck["opt"])
        rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        state = ck["state"]
        print(f"resumed {a.ckpt} at step {state['step']} ({state['images']} images)", flush=True)
    elif a.init:
        ck = torch.load(a.init, map_location="cpu", weights_only=False)
        net.load_state_dict(ck["ema"])
        ema.load_state_dict(ck["ema"])
        # images seen before this schedule, so the learning curve counts every crop the weights saw
        state["init"] = {"from": str(a.init), "step": ck["state"]["step"],
                         "images": ck["state"].get("init", {}).get("images", 0) + ck["state"]["images"]}
        print(f"new schedule from {a.init} ({state['init']['images']} images seen)", flush=True)
    state["sittings"].append({"start_step": state["step"], "commit": commit, "threads": a.threads,
                              "args": {k: str(v) for k, v in vars(a).items()}})
    name = a.ckpt.stem
    (a.runs / name).mkdir(parents=True, exist_ok=True)
    print(json.dumps({"params": n_params(net), "train_frames": len(fs), "hard_negatives": len(hard),
                      "steps": a.steps, "commit": commit}), flush=True)

    arch = {"name": a.arch, "nc": nc, "history": 0 if fs.colour else HISTORY, "dataset": a.data}

    def save():
        a.ckpt.parent.mkdir(parents=True, exist_ok=True)
        tmp = a.ckpt.with_suffix(".tmp")
        torch.save({"model": net.state_dict(), "ema": ema.state_dict(), "opt": opt.state_dict(),
                    "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "state": state,
                    "arch": arch}, tmp)
        tmp.replace(a.ckpt)

    def images_seen():
        return state.get("init", {}).get("images", 0) + state["images"]

    t0 = time.time()
    wall0 = state["wall_s"]
    last_save = t0
    run = {"loss": 0.0, "heat": 0.0, "box": 0.0, "n": 0}
    while state["step"] < a.steps:
        if a.minutes and time.time() - t0 > a.minutes * 60:
            break
        lr = lr_at(state["step"], a.steps, a.lr)
        for g in opt.param_groups:
            g["lr"] = lr
        idx = rng.choice(len(fs), a.batch, p=weights)
        focus = None
        if hard:
            focus = [None] * a.batch
            for k in np.flatnonzero(rng.random(a.batch) < a.p_hard):
                idx[k], focus[k] = hard[rng.integers(len(hard))]
        x, th, tb, tw, tn = batch(fs, idx, cw, ch, rng, nc, a.p_aligned, a.p_still, focus,
                                  a.smooth_sigma)
        net.train()
        heat, ltrb = net(x)
        lh = focal_loss(heat, th, tn)
        lb = giou_loss(ltrb, tb, tw)
        loss = lh + a.box_weight * lb
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
        opt.step()
        state["step"] += 1
        state["images"] += len(idx)
        step = state["step"]
        d = min(0.999, (1 + step) / (10 + step))
        with torch.no_grad():
            for pe, pn in zip(ema.state_dict().values(), net.state_dict().values()):
                if pe.dtype.is_floating_point:
                    pe.mul_(d).add_(pn.detach(), alpha=1 - d)
                else:
                    pe.copy_(pn)
        run["loss"] += loss.item()
        run["heat"] += lh.item()
        run["box"] += lb.item()
        run["n"] += 1
        if step % 50 == 0:
            el = time.time() - t0
            n = run.pop("n")
            row = {"step": step, "images": state["images"], "lr": lr, **{k: round(v / n, 4) for k, v in run.items()}}
            state["curve"].append(row)
            print(f"step {step} t {el/60:.1f}m lr {lr:.2e} " + " ".join(f"{k} {v/n:.4f}" for k, v in run.items())
                  + f" img/s {(state['images'] - state['sittings'][-1]['start_step'] * a.batch) / el:.1f}", flush=True)
            run = {"loss": 0.0, "heat": 0.0, "box": 0.0, "n": 0}
        if step % a.snapshot_every == 0:
            torch.save({"model": ema.state_dict(), "step": step, "images": images_seen(), "arch": arch},
                       a.runs / name / f"snap_{step:06d}.pt")
        if time.time() - last_save > a.save_min * 60:
            state["wall_s"] = wall0 + time.time() - t0
            save()
            last_save = time.time()
    state["wall_s"] = wall0 + time.time() - t0
    save()
    torch.save({"model": ema.state_dict(), "step": state["step"], "images": images_seen(), "arch": arch}, a.runs / name / "last.pt")
    print(f"stopped at step {state['step']} of {a.steps}, {state['images']} images, "
          f"{state['wall_s']/60:.1f} min in all", flush=True)


if __name__ == "__main__":
    main()
