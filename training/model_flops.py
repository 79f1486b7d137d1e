"""Count the floating-point operations of one inference of an ONNX detector at a given input size.

    .venv/bin/python model_flops.py ../models/uavdet_ir.onnx 320x256
    .venv/bin/python model_flops.py ../../shared/models/coco/yolox_nano.onnx 416x416

Prints GFLOPs = 2 x multiply-accumulates of the Conv, ConvTranspose, MatMul and Gemm nodes (the
convention of Ultralytics and YOLOX; element-wise ops, activations and pooling are not counted).
The value goes into the model card as `gflops` at `native_size`; the Rust detector scales it by
the input area for other sizes (exact for fully convolutional nets like ours).
"""

from __future__ import annotations

import argparse
import math

import onnx
from onnx import shape_inference


def dims(vi):
    return [d.dim_value for d in vi.type.tensor_type.shape.dim]


def macs(path: str, width: int, height: int) -> int:
    model = onnx.load(path)
    inputs = [i for i in model.graph.input if i.name not in {t.name for t in model.graph.initializer}]
    shape = inputs[0].type.tensor_type.shape
    for d, v in zip(shape.dim, [1, 3, height, width]):
        d.ClearField("dim_param")
        d.dim_value = v
    model = shape_inference.infer_shapes(model)
    g = model.graph
    known = {vi.name: dims(vi) for vi in list(g.value_info) + list(g.input) + list(g.output)}
    known.update({t.name: list(t.dims) for t in g.initializer})
    total = 0
    for node in g.node:
        if node.op_type in ("Conv", "ConvTranspose"):
            w = known[node.input[1]]  # [out, in/groups, kh, kw] (ConvTranspose: [in, out/groups, ...])
            out = known.get(node.output[0])
            if not out or 0 in out:
                raise SystemExit(f"{node.name}: output shape unknown after shape inference")
            if node.op_type == "Conv":
                total += math.prod(out) * math.prod(w[1:])
            else:
                x = known[node.input[0]]
                total += math.prod(x) * math.prod(w[1:])
        elif node.op_type in ("MatMul", "Gemm"):
            a, b = known.get(node.input[0]), known.get(node.input[1])
            if not a or not b:
                raise SystemExit(f"{node.name}: operand shapes unknown after shape inference")
            k = a[-1]
            out = known[node.output[0]]
            total += math.prod(out) * k
    return total


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("size", help="WxH")
    a = ap.parse_args()
    w, h = (int(v) for v in a.size.lower().split("x"))
    print(f"{2 * macs(a.model, w, h) / 1e9:.4f}")


if __name__ == "__main__":
    main()
