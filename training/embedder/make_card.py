"""Write the card of an exported embedder (`NAME.toml` beside `NAME.onnx`), with a `[check]`: the
vectors ONNX Runtime gives for boxes of a generated frame through `crops.sample`, which the Rust
embedder must reproduce (`tests/embedder.rs`).

    python3 embedder/make_card.py ../models/uavemb_ir.onnx --ckpt checkpoints/uavemb_ir.pt \
        --eval runs/embedder/val.json --notes "..."
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

import crops as C

CHECK_W, CHECK_H = 64, 48
CHECK_BOXES = [[10.0, 8.0, 12.0, 9.0], [40.5, 20.25, 6.0, 14.0], [-3.0, 30.0, 10.0, 10.0],
               [55.0, 40.0, 3.0, 2.0]]


def check_frame(w: int, h: int) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w]
    return ((7 * x + 13 * y + (x * y) // 5) % 256).astype(np.uint8)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("onnx")
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--eval", help="evaluate.py's JSON output")
    ap.add_argument("--notes", default="")
    a = ap.parse_args()
    onnx = Path(a.onnx)
    frame = check_frame(CHECK_W, CHECK_H)
    x = np.stack([C.sample(frame, b)[None] for b in CHECK_BOXES]).astype(np.float32)
    sess = ort.InferenceSession(str(onnx), providers=["CPUExecutionProvider"])
    emb = sess.run(None, {"crops": x})[0]
    state = torch.load(a.ckpt, weights_only=False)["state"]
    lines = [
        f"# {onnx.stem}: appearance embedder for thermal targets (training/embedder/).",
        f"# Trained on ir-drone train tracklets: {state['step']} steps, "
        f"{state['curve'][-1][1]} crops, {state['seconds'] / 60:.1f} min on one CPU thread.",
    ]
    if a.notes:
        lines += [f"# {line}" for line in a.notes.splitlines()]
    if a.eval:
        report = json.loads(Path(a.eval).read_text())
        for name, gaps in report.items():
            cells = ", ".join(f"gap {g}: {v['rank1']:.3f}" for g, v in gaps.items())
            lines.append(f"# val rank-1 within multi-object videos, {name}: {cells}")
    lines += [
        f'input_size = "{C.SIZE}x{C.SIZE}"',
        "channels = 1",
        'crop = "square"',
        f"context = {C.CONTEXT}",
        f"min_side = {C.MIN_SIDE}",
        "mean = [0.0]",
        "std = [1.0]",
        f"dim = {emb.shape[1]}",
        f"file_size_bytes = {onnx.stat().st_size}",
        "",
        "[check]",
        f"width = {CHECK_W}",
        f"height = {CHECK_H}",
        f"boxes = {json.dumps(CHECK_BOXES)}",
        "embeddings = [",
        *[f"  [{', '.join(f'{v:.7g}' for v in row)}]," for row in emb],
        "]",
    ]
    onnx.with_suffix(".toml").write_text("\n".join(lines) + "\n")
    print(onnx.with_suffix(".toml"))


if __name__ == "__main__":
    main()
