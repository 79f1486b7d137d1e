"""Adds the SOAR state's `activation` output to an exported detector: the mean magnitude of its
stride-32 feature map (the input of the FPN's top lateral conv, /net/l32), one number per image.
The model card names it (`activation_output = "activation"`); detections are unchanged.

    .venv/bin/python activation_output.py ../models/uavdet_ir.onnx   # in place

export.py calls `add_activation_output` on every export.
"""

from __future__ import annotations

import sys
from pathlib import Path

import onnx
from onnx import TensorProto, helper

NAME = "activation"
# the coarsest feature map: what the FPN's top lateral 1x1 conv reads
LATERAL = "/net/l32/l32.0/Conv"


def add_activation_output(m: onnx.ModelProto) -> onnx.ModelProto:
    g = m.graph
    if any(o.name == NAME for o in g.output):
        return m
    node = next((n for n in g.node if n.name == LATERAL), None)
    if node is None:
        raise SystemExit(f"no node {LATERAL} in the graph: not a uavdet model")
    p32 = node.input[0]
    g.node.append(helper.make_node("Abs", [p32], [f"{NAME}_abs"], name=f"/{NAME}/Abs"))
    g.node.append(helper.make_node("ReduceMean", [f"{NAME}_abs"], [NAME], name=f"/{NAME}/ReduceMean", keepdims=0))
    g.output.append(helper.make_tensor_value_info(NAME, TensorProto.FLOAT, []))
    onnx.checker.check_model(m)
    return m


def main():
    for p in map(Path, sys.argv[1:]):
        m = add_activation_output(onnx.load(str(p)))
        onnx.save(m, str(p))
        print(f"{p}: output `{NAME}` ({p.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
