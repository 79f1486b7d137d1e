"""Crops of labelled objects for the thermal appearance embedder (`uavemb_ir`).

The crop is what `src/appearance/onnx.rs` samples at run time, so both sides must agree:
a square of side `context * max(w, h)` (at least `MIN_SIDE` px) centred on the box, sampled
bilinearly at `size x size` points (pixel centres; coordinates outside the frame clamp to its
edge), grey values / 255. `sample()` is that definition in numpy.

Cache (git-ignored), built by `python3 embedder/crops.py` from ir-drone train (val with
`--split val`, for evaluation only): training/.cache/embedder/<split>.npz with
  crops    uint8 [N, S, S]  each box sampled at `TRAIN_CONTEXT` x the run-time context, so
                            training can jitter scale and position inside it
  ident    int32 [N]        identity = (video, object id), numbered from 0
  video    int32 [N]        video index into `videos`
  frame    int32 [N]        frame index in the video
  cls      int32 [N]        class index (data.CLASSES)
  videos   str   [V]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
import data  # noqa: E402

SIZE = 32  # run-time crop size (the model card's input_size)
CONTEXT = 2.0  # run-time crop side / max(w, h)
MIN_SIDE = 8.0
TRAIN_CONTEXT = 1.5  # cached crops cover 1.5x the run-time side, for jitter
CACHE_SIZE = 48  # cached crop size: 32 px at the run-time side


def sample(frame: np.ndarray, box, size: int = SIZE, context: float = CONTEXT) -> np.ndarray:
    """The run-time crop of `box` = (x, y, w, h) in the grey frame `frame` (uint8 [H, W]), as
    float32 [size, size] in [0, 1]."""
    x, y, w, h = (float(v) for v in box)
    side = max(context * max(w, h), MIN_SIDE)
    cx, cy = x + w / 2.0, y + h / 2.0
    step = side / size
    # Pixel centres of the output grid, in source pixel coordinates (pixel i covers [i, i+1)).
    g = (np.arange(size) + 0.5) * step - side / 2.0 - 0.5
    sx, sy = cx + g, cy + g
    H, W = frame.shape
    x0 = np.floor(sx).astype(np.int64)
    y0 = np.floor(sy).astype(np.int64)
    fx, fy = (sx - x0).astype(np.float32), (sy - y0).astype(np.float32)
    xa, xb = np.clip(x0, 0, W - 1), np.clip(x0 + 1, 0, W - 1)
    ya, yb = np.clip(y0, 0, H - 1), np.clip(y0 + 1, 0, H - 1)
    f = frame.astype(np.float32) / 255.0
    top = f[ya][:, xa] * (1 - fx) + f[ya][:, xb] * fx
    bot = f[yb][:, xa] * (1 - fx) + f[yb][:, xb] * fx
    return top * (1 - fy)[:, None] + bot * fy[:, None]


def cache_path(split: str) -> Path:
    return data.HERE / ".cache" / "embedder" / f"{split}.npz"


def build(split: str) -> Path:
    root = data.data_dir("ir-drone") / split
    names = data.split_names(data.data_dir("ir-drone"), split)
    crops, ident, video, frame_ix, cls = [], [], [], [], []
    idents: dict[tuple[int, int], int] = {}
    for v, name in enumerate(names):
        label = json.loads((root / f"{name}.json").read_text())
        frames = data.decode_frames(root / f"{name}.mp4", label["width"], label["height"])
        for t, objects in enumerate(label["objects"][: len(frames)]):
            for o in objects:
                key = (v, int(o["id"]))
                idents.setdefault(key, len(idents))
                c = sample(frames[t], o["box"], CACHE_SIZE, CONTEXT * TRAIN_CONTEXT)
                crops.append(np.round(c * 255.0).astype(np.uint8))
                ident.append(idents[key])
                video.append(v)
                frame_ix.append(t)
                cls.append(data.CLASS_INDEX[o["cls"].upper()])
        print(f"{split} {v + 1}/{len(names)} {name}: {len(crops)} crops", flush=True)
    out = cache_path(split)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, crops=np.stack(crops), ident=np.array(ident, np.int32),
             video=np.array(video, np.int32), frame=np.array(frame_ix, np.int32),
             cls=np.array(cls, np.int32), videos=np.array(names))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", default="train", choices=["train", "val"])
    print(build(ap.parse_args().split))


if __name__ == "__main__":
    main()
