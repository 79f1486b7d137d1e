"""Learning curve: val drone AP50 (and P/R at 0.25, mean IoU) of the EMA snapshots of a run,
against the images seen. Runs the PyTorch model directly (the same graph as the ONNX export),
on one labelled val frame in `--every` (history from the real previous frames).

    .venv/bin/python curve.py runs/uavdet_ir_v2 --every 10 --json runs/uavdet_ir_v2/curve.json
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from data import CLASSES, DEFAULT_DATASET, FrameSet
from evaluate import evaluate
from model import Export, load


class TorchSession:
    """The part of onnxruntime.InferenceSession that `evaluate` uses."""

    class _Input:
        name = "images"

    def __init__(self, net):
        self.model = Export(net).eval()

    def get_inputs(self):
        return [self._Input()]

    def run(self, _outputs, feed):
        with torch.no_grad():
            return [self.model(torch.from_numpy(feed["images"])).numpy()]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--history", default="raw", choices=["raw", "aligned", "still"])
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    torch.set_num_threads(1)
    snaps = sorted(a.run.glob("snap_*.pt"))
    # the dataset the run trained on (recorded in its snapshots since `--data`)
    dataset = torch.load(snaps[0], map_location="cpu", weights_only=False).get("arch", {}).get("dataset", DEFAULT_DATASET)
    val = FrameSet("val", dataset)
    rows = []
    done = {}
    if a.json and a.json.exists():
        done = {r["snapshot"]: r for r in json.loads(a.json.read_text())}
    for snap in snaps:
        if snap.name in done:
            rows.append(done[snap.name])
            continue
        ck = torch.load(snap, map_location="cpu", weights_only=False)
        net = load(snap, len(CLASSES))
        r = evaluate(TorchSession(net), val, 320, 256, 0.25, 0.5, a.every, history=a.history)
        d = r["classes"]["drone"]
        rows.append({"snapshot": snap.name, "step": ck["step"], "images": ck["images"], "drone_ap50": d["ap50"],
                     "drone_ap50_95": d["ap50_95"], "precision": d["precision"], "recall": d["recall"],
                     "mean_iou": r["drone_mean_iou"],
                     "false_drones_per_100_negative_frames": r["false_drones_per_100_negative_frames"],
                     "map50": r["map50"], "frames": r["frames"]})
        print(json.dumps(rows[-1]), flush=True)
        if a.json:
            a.json.write_text(json.dumps(rows, indent=1))
    print("| images seen | step | drone AP50 | AP50-95 | P@0.25 | R@0.25 | mean IoU | false drones /100 neg. frames |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['images']} | {r['step']} | {r['drone_ap50']:.3f} | {r['drone_ap50_95']:.3f} | {r['precision']:.3f} | "
              f"{r['recall']:.3f} | {r['mean_iou']} | {r['false_drones_per_100_negative_frames']} |")


if __name__ == "__main__":
    main()
