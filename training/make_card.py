"""Write the model card `models/NAME.toml` from a training run and an evaluation.

    .venv/bin/python make_card.py --onnx ../models/uavdet_ir.onnx --run runs/r1 --eval runs/r1/eval.json \
        --command ".venv/bin/python train.py --minutes 25 --out runs/r1"

The schema is the one the Rust side reads (src/detect/onnx/card.rs): top-level classes, layout,
input, licence, provenance, and free-form [metrics], [training], [latency] tables.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from data import CLASSES
from model import MAX_STRIDE, UAVDet, n_params
from model_flops import macs


def q(s):
    return json.dumps(s)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--onnx", type=Path, required=True)
    ap.add_argument("--run", type=Path, required=True)
    ap.add_argument("--eval", type=Path, required=True)
    ap.add_argument("--command", required=True)
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--notes", default="")
    ap.add_argument("--commit", help="commit holding the training code (default: the run's HEAD)")
    a = ap.parse_args()

    info = json.loads((a.run / "info.json").read_text())
    if a.commit:
        info["commit"] = a.commit
    ev = json.loads(a.eval.read_text())
    sizes = list(ev["sizes"])
    size_mb = a.onnx.stat().st_size / 1e6
    name = a.onnx.stem
    L = []
    L.append(f"# Model card for {name}.onnx (written by training/make_card.py; see training/README.md)")
    L.append(f"name = {q(name)}")
    L.append("description = " + q(
        "uavdet_ir: small anchor-free thermal-IR detector (drone, bird, airplane, helicopter); "
        "space-to-depth stem, FPN, one stride-4 head, "
        f"{n_params(UAVDet(len(CLASSES))) / 1e6:.2f} M parameters, {size_mb:.1f} MB"))
    L.append(f"classes = [{', '.join(q(c) for c in CLASSES)}]")
    L.append('layout = "ultralytics"  # output0 [1, 4+nc, N]: cx, cy, w, h (input px), sigmoid scores')
    L.append('output = "output0"')
    L.append(f"gflops = {2 * macs(str(a.onnx), 320, 256) / 1e9:.4f}  # at native_size (training/model_flops.py)")
    L.append('licence = "MIT OR Apache-2.0"  # the weights; training data CC0 1.0')
    L.append("provenance = " + q(
        "Trained from scratch by training/train.py (our own code, no third-party weights) on the train "
        "split of ../shared/data/ir-drone (Svanstrom, Alonso-Fernandez, Englund, 'A dataset for "
        "multi-sensor drone detection', Data in Brief 2021, CC0 1.0; IR videos 320x256), "
        f"{info['train_frames']} frames (one labelled frame in {info['args']['step']} from each of the 217 train videos); "
        "validated on the val split only (splits.json)."))
    L.append("")
    L.append("[input]")
    L.append('name = "images"')
    L.append('colour = "rgb"  # grey frames replicated to the 3 channels (the net averages them)')
    L.append('scale = "unit"  # value / 255')
    L.append('resize = "letterbox"')
    L.append('anchor = "centre"')
    L.append("pad_value = 114")
    L.append('native_size = "320x256"  # no padding at the native size')
    L.append("dynamic = true")
    L.append(f"stride = {MAX_STRIDE}  # H and W must be multiples of 32")
    L.append(f"sizes = [{', '.join(q(s) for s in sizes)}]  # measured below")
    L.append("")
    L.append("[training]")
    L.append(f"command = {q('cd training && ' + a.command)}")
    L.append(f"wall_time_min = {info.get('wall_s', 0) / 60:.1f}")
    L.append(f"steps = {info.get('steps', 0)}")
    L.append(f"images_seen = {info.get('images', 0)}")
    L.append(f"threads = {info['args']['threads']}  # one CPU thread, no GPU")
    L.append(f"batch = {info['args']['batch']}")
    L.append(f"crop = {q(info['args']['crop'])}")
    L.append(f"train_frames = {info['train_frames']}")
    L.append(f"commit = {q(info.get('commit', ''))}  # the code commit the run started from")
    prev = info.get("init_run")
    if prev:
        L.append(f"init = {q(info['args']['init'])}  # fine-tuned from this earlier run (below)")
        p = prev["args"]
        init_cmd = f"cd training && OMP_NUM_THREADS=1 .venv/bin/python train.py --minutes {p['minutes']} --out {p['out']}"
        L.append(f"init_command = {q(init_cmd)}")
        L.append(f"init_wall_time_min = {prev['wall_s'] / 60:.1f}")
        L.append(f"init_steps = {prev['steps']}")
        L.append(f"total_wall_time_min = {(prev['wall_s'] + info.get('wall_s', 0)) / 60:.1f}  # both runs")
    L.append("")
    first = ev["sizes"][sizes[0]]
    L.append("[metrics]")
    L.append('split = "val"  # the 54 val videos; frames below = how many were evaluated')
    L.append(f"score_threshold = {a.conf}  # precision / recall / F1 at IoU 0.5 for scores >= this")
    L.append(f"nms_iou = {first.get('nms_iou', 0.5)}")
    L.append('ap = "COCO-style 101-point interpolated; AP50-95 = mean over IoU 0.50:0.05:0.95"')
    L.append(f"file_size_bytes = {a.onnx.stat().st_size}")
    if a.notes:
        L.append(f"notes = {q(a.notes)}")
    for s in sizes:
        r = ev["sizes"][s]
        if "classes" not in r:
            continue
        L.append("")
        L.append(f'[metrics."{s}"]')
        L.append(f"frames = {r['frames']}")
        L.append(f"map50 = {r['map50']}")
        L.append(f"map50_95 = {r['map50_95']}")
        for c, m in r["classes"].items():
            L.append(f"{c} = {{ " + ", ".join(f"{k} = {v}" for k, v in m.items()) + " }")
    L.append("")
    L.append("[latency]")
    lat = [ev["sizes"][s]["latency"] for s in sizes if "latency" in ev["sizes"][s]]
    if lat:
        L.append(f'what = "ONNX Runtime {ev.get("ort_version", "")} CPU, {lat[0]["threads"]} intra-op threads, '
                 f'model run only (no decode), {lat[0]["runs"]} runs after warm-up"')
        L.append(f"machine = {q(ev.get('machine', '2-core VM, shared with other builds'))}")
    for s in sizes:
        if "latency" in ev["sizes"][s]:
            r = ev["sizes"][s]["latency"]
            L.append(f'"{s}" = {{ median_ms = {r["median_ms"]}, p95_ms = {r["p95_ms"]}, min_ms = {r["min_ms"]}, '
                     f'loadavg_1m = {r["loadavg_1m"]} }}')
    out = a.onnx.with_suffix(".toml")
    out.write_text("\n".join(L) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    main()
