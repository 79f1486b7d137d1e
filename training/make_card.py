"""Write the model card `models/NAME.toml` from the training checkpoint and `uavtrack`'s own
evaluation of the exported model (see benchmarks/detector_v2.sh for the commands).

    .venv/bin/python make_card.py --onnx ../models/uavdet_ir.onnx --ckpt checkpoints/uavdet_ir_v2.pt \
        --eval 320x256=EVAL.json [--eval 640x512=...] --stills STILLS.json --negatives NEG.json \
        --latency 320x256=summary.json [...] --box-bias bias.json --curve runs/uavdet_ir_v2/curve.json

`--eval`, `--stills` and `--negatives` are `uavtrack eval detect --json` outputs (every labelled
val frame: with the frame history, as stills, and on the videos without a drone only);
`--latency` are `uavtrack detect` summary.json files (one thread). The schema is the one the
Rust side reads (src/detect/onnx/card.rs): top-level classes, layout, input, licence,
provenance, and free-form [metrics], [training], [latency] tables.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from data import CLASSES, HISTORY, source
from model import MAX_STRIDE, load, n_params
from model_flops import macs


def q(s):
    return json.dumps(s)


SENSORS = {
    "ir-drone": {"what": "thermal-IR detector", "videos": "IR videos 320x256", "train_videos": 217,
                 "val_videos": 54, "latency_video": "val/IR_DRONE_022",
                 "colour": "grey frames: with history the channels are [t, t-1, t-2]"},
    "rgb-drone": {"what": "visible-light (RGB) detector", "train_videos": 170, "val_videos": 44,
                  "videos": "visible-light videos 640x512, trained at half size (320x256), as luma",
                  "latency_video": "the first val drone video (640x512, letterboxed to the input)",
                  "colour": "colour frames are read as BT.601 luma (trained on grey); with history the channels are [t, t-1, t-2]"},
}


def pairs(items):
    out = {}
    for item in items:
        k, v = item.split("=", 1)
        out[k] = Path(v)
    return out


def metric_lines(report):
    lines = [f"frames = {report['frames']}"]
    for name, m in report["classes"].items():
        vals = ", ".join(f"{k} = {round(v, 4) if isinstance(v, float) else v}" for k, v in m.items() if v is not None)
        lines.append(f"{name} = {{ {vals} }}")
    return lines


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--onnx", type=Path, required=True)
    ap.add_argument("--ckpt", type=Path, required=True)
    ap.add_argument("--eval", nargs="+", required=True, help="SIZE=eval.json")
    ap.add_argument("--stills", type=Path, required=True)
    ap.add_argument("--negatives", type=Path, required=True)
    ap.add_argument("--latency", nargs="+", default=[], help="SIZE=summary.json")
    ap.add_argument("--box-bias", type=Path, required=True)
    ap.add_argument("--curve", type=Path, nargs="+", default=[], help="curve.py JSON of each schedule, in order")
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--native-size", default="320x256",
                    help="the size the model runs at when none is asked for (chosen on train)")
    ap.add_argument("--smooth-sigma", type=float, default=0.0,
                    help="input.smooth_sigma: Gaussian smoothing before the model (chosen on train)")
    ap.add_argument("--notes", default="")
    a = ap.parse_args()

    ck = torch.load(a.ckpt, map_location="cpu", weights_only=False)
    state, arch = ck["state"], ck.get("arch", {})
    dataset = arch.get("dataset", "ir-drone")
    sensor = SENSORS[source(dataset)]
    first = state["sittings"][0]
    bias = json.loads(a.box_bias.read_text())
    evals = {s: json.loads(p.read_text()) for s, p in pairs(a.eval).items()}
    stills = json.loads(a.stills.read_text())
    neg = json.loads(a.negatives.read_text())
    size_mb = a.onnx.stat().st_size / 1e6
    name = a.onnx.stem
    L = [f"# Model card for {name}.onnx (written by training/make_card.py; see training/README.md)"]
    L.append(f"name = {q(name)}")
    L.append("description = " + q(
        f"{name} {arch.get('name', 'v2')}: small anchor-free {sensor['what']} (drone, bird, airplane, "
        "helicopter) that sees the frame and the two before it; space-to-depth stem, FPN, one stride-4 "
        f"head, {n_params(load(a.ckpt, len(CLASSES))) / 1e6:.2f} M parameters, {size_mb:.1f} MB"))
    L.append(f"classes = [{', '.join(q(c) for c in CLASSES)}]")
    L.append('layout = "ultralytics"  # output0 [1, 4+nc, N]: cx, cy, w, h (input px), sigmoid scores')
    L.append('output = "output0"')
    L.append('activation_output = "activation"  # mean |stride-32 features|: the SOAR state (activation_output.py)')
    nw, nh = (int(v) for v in a.native_size.split("x"))
    L.append(f"gflops = {2 * macs(str(a.onnx), nw, nh) / 1e9:.4f}  # at native_size (training/model_flops.py)")
    L.append('licence = "MIT OR Apache-2.0"  # the weights; training data CC0 1.0')
    L.append("provenance = " + q(
        "Trained from scratch by training/train.py (our own code, no third-party weights) on the train "
        f"split of ../shared/data/{dataset} (Svanstrom, Alonso-Fernandez, Englund, 'A dataset for "
        f"multi-sensor drone detection', Data in Brief 2021, CC0 1.0; {sensor['videos']}): every labelled "
        f"frame of the {sensor['train_videos']} train videos, half the crops from drone videos and half "
        "from bird/airplane/helicopter videos; validated on the val split only (splits.json)."))
    L.append("")
    L.append("[input]")
    L.append('name = "images"')
    L.append(f'colour = "rgb"  # {sensor["colour"]}')
    L.append('scale = "unit"  # value / 255')
    L.append('resize = "letterbox"')
    L.append('anchor = "centre"')
    L.append("pad_value = 114")
    L.append(f'native_size = "{a.native_size}"  # the size it runs at when none is asked for')
    L.append("dynamic = true")
    L.append(f"stride = {MAX_STRIDE}  # H and W must be multiples of 32")
    L.append(f"sizes = [{', '.join(q(s) for s in evals)}]  # measured below")
    L.append(f"history = {HISTORY}  # a still image (no earlier frame) is [t, t, t]; training saw that case 15% of the time")
    if a.smooth_sigma:
        L.append(f"smooth_sigma = {a.smooth_sigma}  # Gaussian smoothing of each resized frame (input px)")
    L.append("")
    L.append("[training]")
    ckpt = f"checkpoints/{a.ckpt.name}"
    train = "OMP_NUM_THREADS=1 .venv/bin/python train.py"
    command = f"{train} --steps {first['args']['steps']} --ckpt {ckpt}"
    for k in ("data", "arch", "lr", "fold", "hard", "p_hard"):
        if first["args"].get(k) not in (None, "", "None", "0.003", "0.0", "ir-drone", "v2"):
            command += f" --{k.replace('_', '-')} {first['args'][k]}"
    init = state.get("init")
    if init:  # a second schedule started from an earlier checkpoint's EMA weights
        command += f" --init {init['from']}"
    L.append(f"command = {q('cd training && ' + command)}")
    if init:
        L.append(f"init = {q(init['from'])}  # its own schedule: {init['step']} steps, {init['images']} images")
    L.append(f"checkpoint = {q('training/' + ckpt)}  # resumable: weights, EMA, optimiser, step, data-order RNG")
    L.append(f"steps = {state['step']}  # of this schedule")
    L.append(f"images_seen = {state['images'] + (init['images'] if init else 0)}  # all schedules")
    L.append(f"wall_time_min = {state['wall_s'] / 60:.1f}")
    L.append(f"sittings = {len(state['sittings'])}  # resumed from the checkpoint this many times minus one")
    L.append("threads = 1  # one CPU thread, no GPU")
    L.append(f"batch = {first['args']['batch']}")
    L.append(f"crop = {q(first['args']['crop'])}")
    L.append(f"p_still = {first['args']['p_still']}")
    L.append(f"p_aligned = {first['args']['p_aligned']}")
    L.append(f"commit = {q(first['commit'])}  # the code commit the run started from")
    L.append(f"box_bias = [{bias['box_bias'][0]}, {bias['box_bias'][1]}]  # px added to w, h in the export (fit_box_bias.py on train)")
    L.append("")
    L.append("[metrics]")
    L.append(f'split = "val"  # the {sensor["val_videos"]} val videos, every labelled frame (uavtrack eval detect)')
    L.append(f"score_threshold = {a.conf}  # precision / recall / F1 / mean IoU at IoU 0.5 for scores >= this")
    L.append('ap = "COCO-style 101-point interpolated; AP50-95 = mean over IoU 0.50:0.05:0.95"')
    L.append(f"file_size_bytes = {a.onnx.stat().st_size}")
    per100 = 100 * neg["classes"]["drone"]["false_positives"] / neg["frames"]
    L.append(f"false_drones_per_100_frames_without_drone = {per100:.3f}  # bird/airplane/helicopter val videos, {neg['frames']} frames")
    if a.notes:
        L.append(f"notes = {q(a.notes)}")
    for s, r in evals.items():
        L.append("")
        L.append(f'[metrics."{s}"]')
        L += metric_lines(r)
    L.append("")
    L.append(f'[metrics."{a.native_size}-stills"]  # every frame alone: the history filled with the frame itself')
    L += metric_lines(stills)
    if a.curve:
        L.append("")
        L.append("[metrics.curve]  # val drone AP50 of the EMA snapshots (Python evaluator, one labelled frame in 10)")
        rows = [r for c in a.curve for r in json.loads(c.read_text())]
        L.append(f"images_seen = [{', '.join(str(r['images']) for r in rows)}]")
        L.append(f"drone_ap50 = [{', '.join(str(r['drone_ap50']) for r in rows)}]")
    L.append("")
    L.append("[latency]")
    L.append('what = "uavtrack detect: the whole detector call (history stack, resize, ONNX Runtime 1.32 CPU on 1 '
             f'thread, decoding, NMS), per frame of {sensor["latency_video"]}"')
    for s, p in pairs(a.latency).items():
        summ = next(iter(json.loads(p.read_text()).values()))
        L.append(f'"{s}" = {{ median_ms = {summ["detector_ms_median"]:.2f}, p95_ms = {summ["detector_ms_p95"]:.2f}, '
                 f'mean_ms = {summ["detector_ms_mean"]:.2f} }}')
    out = a.onnx.with_suffix(".toml")
    out.write_text("\n".join(L) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    main()
