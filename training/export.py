"""Export a checkpoint to ONNX (Ultralytics layout, dynamic H/W) and check it against PyTorch.

    .venv/bin/python export.py runs/r1/last.pt ../models/uavdet_ir.onnx

Output `output0` [1, 4+nc, N], N = (H/4)*(W/4): rows 0..3 cx, cy, w, h in input pixels, rows 4..
sigmoid class scores (3x3 peak-suppressed). Input `images` [1, 3, H, W] float in [0, 1]: grey
frames [t, t-1, t-2] (a still image: [t, t, t]), H and W multiples of 32.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import onnx
import onnxruntime as ort
import torch

from activation_output import add_activation_output
from data import CLASSES, DEFAULT_DATASET, HISTORY, FrameSet, letterbox, source
from model import MAX_STRIDE, Export, fuse_space_to_depth, load

DESCRIPTIONS = {
    "ir-drone": "uavdet_ir: thermal drone/bird/airplane/helicopter detector",
    "rgb-drone": "uavdet_rgb: visible-light drone/bird/airplane/helicopter detector (grey temporal input)",
}


def weights_to_fp16(m: onnx.ModelProto, min_elements: int = 64) -> int:
    """Store the large float initializers as float16, each behind a Cast back to float: the file
    halves, and ONNX Runtime folds the Casts when it loads the model, so inference is unchanged
    (fp32 arithmetic on weights rounded to fp16). Returns how many were converted."""
    from onnx import helper, numpy_helper

    g = m.graph
    casts, keep = [], []
    for init in g.initializer:
        w = numpy_helper.to_array(init)
        if init.data_type != onnx.TensorProto.FLOAT or w.size < min_elements:
            keep.append(init)
            continue
        keep.append(numpy_helper.from_array(w.astype(np.float16), init.name + "_fp16"))
        casts.append(helper.make_node("Cast", [init.name + "_fp16"], [init.name], to=onnx.TensorProto.FLOAT,
                                      name=init.name + "_cast"))
    del g.initializer[:]
    g.initializer.extend(keep)
    nodes = casts + list(g.node)
    del g.node[:]
    g.node.extend(nodes)
    return len(casts)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("ckpt", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--opset", type=int, default=17)
    ap.add_argument("--box-bias", type=float, nargs=2, default=(0.0, 0.0), metavar=("BW", "BH"),
                    help="px added to box width/height (fit_box_bias.py)")
    ap.add_argument("--fp32-weights", action="store_true", help="keep float32 initializers (twice the file)")
    a = ap.parse_args()
    torch.set_num_threads(1)

    net = load(a.ckpt, len(CLASSES))
    arch = torch.load(a.ckpt, map_location="cpu", weights_only=False).get("arch", {})
    dataset = arch.get("dataset", DEFAULT_DATASET)
    # the exported graph uses the strided-conv form; the check below compares it with `model`,
    # the net as trained
    model = Export(net, box_bias=a.box_bias).eval()
    exported = Export(fuse_space_to_depth(net), box_bias=a.box_bias).eval()
    x = torch.zeros(1, 3, 256, 320)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(
        exported, (x,), str(a.out), input_names=["images"], output_names=["output0"],
        dynamic_axes={"images": {2: "height", 3: "width"}, "output0": {2: "anchors"}},
        opset_version=a.opset, do_constant_folding=True, dynamo=False,
    )
    m = add_activation_output(onnx.load(str(a.out)))
    names = {i: c for i, c in enumerate(CLASSES)}
    for k, v in {"names": str(names), "stride": str(MAX_STRIDE), "imgsz": "[256, 320]",
                 "task": "detect", "history": str(arch.get("history", HISTORY)),
                 "box_bias": f"{a.box_bias[0]:.3f},{a.box_bias[1]:.3f}", "description": DESCRIPTIONS[source(dataset)],
                 "license": "MIT OR Apache-2.0"}.items():
        p = m.metadata_props.add()
        p.key, p.value = k, v
    onnx.checker.check_model(m)
    onnx.save(m, str(a.out))
    print(f"wrote {a.out} ({a.out.stat().st_size / 1e6:.2f} MB)")

    # check: ONNX Runtime vs PyTorch on real val frames at several sizes
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(a.out), so, providers=["CPUExecutionProvider"])
    val = FrameSet("val", dataset)
    checks = [((320, 256), 5), ((320, 256), 3000), ((160, 128), 6000), ((640, 512), 9000), ((256, 192), 12000)]
    inputs = []
    for (w, h), i in checks:
        im, _, _ = letterbox(val.stack(min(i, len(val) - 1)), w, h)
        inputs.append(im.transpose(2, 0, 1)[None].astype(np.float32) / 255.0)
    for inp in inputs:
        h, w = inp.shape[2:]
        with torch.no_grad():
            ref = model(torch.from_numpy(inp)).numpy()
        got = sess.run(None, {"images": inp})[0]
        assert got.shape == ref.shape == (1, 4 + len(CLASSES), (h // 4) * (w // 4)), (got.shape, ref.shape)
        box_err = np.abs(got[:, :4] - ref[:, :4]).max()
        sc_err = np.abs(got[:, 4:] - ref[:, 4:])
        # the peak test (x == maxpool(x)) may flip on near-ties (a cell is a peak in one graph and
        # zeroed in the other); count those separately, compare the rest
        flip = (got[:, 4:] == 0) != (ref[:, 4:] == 0)
        flips = int(flip.sum())
        err = float(np.where(flip, 0, sc_err).max())
        print(f"{w}x{h}: shape {got.shape} max|box diff| {box_err:.2e} px, max|score diff| {err:.2e}, "
              f"peak flips {flips}, max score {got[:, 4:].max():.3f}")
        assert box_err < 1e-2 and err < 1e-4 and flips <= 2
    print("onnxruntime matches pytorch")
    if a.fp32_weights:
        return
    n = weights_to_fp16(m)
    onnx.checker.check_model(m)
    onnx.save(m, str(a.out))
    half = ort.InferenceSession(str(a.out), so, providers=["CPUExecutionProvider"])
    for inp in inputs:  # what rounding the weights costs, against the float32 graph checked above
        full, got = sess.run(None, {"images": inp})[0], half.run(None, {"images": inp})[0]
        print(f"fp16 weights, {inp.shape[3]}x{inp.shape[2]}: max|box diff| {np.abs(got[:, :4] - full[:, :4]).max():.2e} px, "
              f"max|score diff| {np.abs(got[:, 4:] - full[:, 4:]).max():.2e}")
    print(f"wrote {a.out} with {n} float16 initializers ({a.out.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    sys.exit(main())
