"""Replays SOAR policies over `soar collect` records of videos they were not trained on: each
window runs at the size the policy chose from the window before (as the runtime does: a video
starts at the largest size), scored by that size's recorded window ACC and GFLOPs. A train-side
selection tool (the tracker's state across a size switch is not replayed; `benchmarks/soar_val.py`
measures the real pipeline).

    .venv/bin/python soar/simulate.py --collect runs/soar/fold1a.jsonl runs/soar/fold1b.jsonl \\
        --policy ../models/soar-conservative.onnx
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np
import onnxruntime as ort

sys.path.insert(0, str(Path(__file__).resolve().parent))
from policy import load, normalise, select_sizes, state  # noqa: E402


def replay(videos, n_sizes, choose):
    """Per video (mean window ACC, GFLOPs, sizes chosen) under `choose(state) -> action`."""
    out = {}
    for name, ws in sorted(videos.items()):
        a_prev2, a_prev, acc, g, chosen = n_sizes - 1, n_sizes - 1, [ws[0]["acc"][-1]], [ws[0]["gflops"][-1]], []
        for j in range(1, len(ws)):
            a = choose(state(ws, j, a_prev, a_prev2, n_sizes))
            acc.append(ws[j]["acc"][a])
            g.append(ws[j]["gflops"][a])
            chosen.append(a)
            a_prev2, a_prev = a_prev, a
        out[name] = (float(np.mean(acc)), float(np.sum(g)), chosen)
    return out


def summary(label, res, base_g):
    drone = [v[0] for k, v in res.items() if "_DRONE_" in k]
    others = [v[0] for k, v in res.items() if "_DRONE_" not in k]
    g = sum(v[1] for v in res.values())
    allacc = np.mean([v[0] for v in res.values()])
    print(f"| {label} | {allacc:.3f} | {np.mean(drone):.3f} | {np.mean(others):.3f} | {g:.0f} | {100 * (1 - g / base_g):.1f}% |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--collect", type=Path, nargs="+", required=True)
    ap.add_argument("--policy", type=Path, nargs="*", default=[])
    a = ap.parse_args()
    header, videos = None, {}
    for f in a.collect:
        header, v = load(f)
        videos.update(v)
    full = len(header["sizes"])
    print(f"{len(videos)} videos, {sum(len(w) for w in videos.values())} windows (mean window ACC per video, "
          "then over videos)\n")
    print("| policy | ACC all | drone videos | others | GFLOPs | saved vs largest |")
    print("|---|---|---|---|---|---|")
    base_g = None
    for i in reversed(range(full)):
        res = replay(videos, full, lambda s, i=i: i)
        base_g = base_g or sum(v[1] for v in res.values())
        summary(f"fixed {header['sizes'][i]}", res, base_g)
    for p in a.policy:
        card = tomllib.loads(p.with_suffix(".toml").read_text())
        h, v = select_sizes(header, videos, card["sizes"])
        lo, hi = np.array(card["feature_min"], np.float32), np.array(card["feature_max"], np.float32)
        sess = ort.InferenceSession(str(p), providers=["CPUExecutionProvider"])
        choose = lambda s: int(sess.run(None, {"input_0": normalise(s[None], lo, hi)})[0][0])  # noqa: E731
        res = replay(v, len(h["sizes"]), choose)
        summary(f"{p.stem} ({' / '.join(card['sizes'])})", res, base_g)


if __name__ == "__main__":
    main()
