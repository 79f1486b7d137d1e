"""Trains a SOAR policy (discrete CQL, d3rlpy) on `uavtrack soar collect` records and writes
models/NAME.onnx (the greedy action of the Q-network, as d3rlpy's `save_policy` writes it) and its card.

    .venv/bin/python soar/train_policy.py --collect runs/soar/fold0.jsonl runs/soar/fold1.jsonl \
        --mode conservative --out ../models/soar-conservative.onnx

The paper's settings: double Q (d3rlpy's DiscreteCQL is a double DQN), MLP 9 -> 256 -> 256 ->
|A|, Adam 1e-4, CQL weight 0.5, discount 0.9, 100,000 iterations. States are scaled to 0..1 by
the training records' min/max per feature (clipped), the same ranges the card gives the runtime.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from policy import MODES, OBS_KEYS, load, normalise, reference_actions, select_sizes, transitions  # noqa: E402

FEATURES = ["size_index", *OBS_KEYS, "prev_action"]


def export_policy(cql, path: Path, torch) -> None:
    """What d3rlpy's `save_policy("x.onnx")` writes (input_0 -> output_0, the greedy action),
    exported with torch.onnx.export: save_policy traces with torch.jit.trace, which torch 2.16
    no longer has."""
    impl = cql._impl

    class Greedy(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.modules_ = impl.modules

        def forward(self, x):
            return impl.predict_best_action(x)

    impl.modules.freeze()
    torch.onnx.export(Greedy(), (torch.rand(1, len(FEATURES)),), str(path), input_names=["input_0"],
                      output_names=["output_0"], dynamic_axes={"input_0": {0: "batch"}, "output_0": {0: "batch"}},
                      opset_version=17, dynamo=False)
    impl.modules.unfreeze()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--collect", type=Path, nargs="+", required=True)
    ap.add_argument("--mode", choices=sorted(MODES), required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--per-video", type=int, default=8, help="diversified trajectories per video")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sizes", nargs="+", help="learn over these of the collected sizes (default all)")
    a = ap.parse_args()

    import d3rlpy
    import torch

    torch.set_num_threads(1)
    header, videos = None, {}
    for f in a.collect:
        h, v = load(f)
        if header is not None and (h["sizes"], h["window"]) != (header["sizes"], header["window"]):
            sys.exit(f"{f}: sizes/window differ from {a.collect[0]}")
        header = h
        videos.update(v)
    header, videos = select_sizes(header, videos, a.sizes)
    w_comp = MODES[a.mode]
    obs, acts, rews, terms = transitions(videos, header, w_comp, a.per_video, a.seed)
    lo, hi = obs.min(0), obs.max(0)
    lo[[0, 8]], hi[[0, 8]] = 0.0, 1.0
    x = normalise(obs, lo, hi)
    refs = np.concatenate([reference_actions(w) for w in videos.values()])
    print(f"{len(videos)} videos, {len(refs)} windows, {len(x)} transitions; reference actions "
          f"{np.bincount(refs, minlength=len(header['sizes'])).tolist()}", flush=True)

    d3rlpy.seed(a.seed)
    dataset = d3rlpy.dataset.MDPDataset(x, acts.reshape(-1, 1), rews, terms,
                                        action_space=d3rlpy.constants.ActionSpace.DISCRETE,
                                        action_size=len(header["sizes"]))
    cql = d3rlpy.algos.DiscreteCQLConfig(
        learning_rate=1e-4, alpha=0.5, gamma=0.9, batch_size=32,
        encoder_factory=d3rlpy.models.encoders.VectorEncoderFactory(hidden_units=[256, 256]),
    ).create(device="cpu:0")
    start = time.time()
    cql.fit(dataset, n_steps=a.steps, n_steps_per_epoch=min(10_000, a.steps), show_progress=False,
            save_interval=10**9, experiment_name=f"soar_{a.mode}", with_timestamp=False,
            logger_adapter=d3rlpy.logging.NoopAdapterFactory())
    minutes = (time.time() - start) / 60
    a.out.parent.mkdir(parents=True, exist_ok=True)
    export_policy(cql, a.out, torch)
    import onnxruntime as ort
    sess = ort.InferenceSession(str(a.out), providers=["CPUExecutionProvider"])
    onnx_actions = sess.run(None, {"input_0": x[:4096]})[0]
    assert (onnx_actions == cql.predict(x[:4096])).all(), "the ONNX policy differs from d3rlpy's"

    # the states the Rust runtime must answer alike (raw: it scales them itself)
    rng = np.random.default_rng(a.seed + 1)
    pick = rng.choice(len(obs), size=min(64, len(obs)), replace=False)
    check_actions = cql.predict(x[pick]).astype(int)
    chosen = cql.predict(x).astype(int)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    fmt = lambda v: "[" + ", ".join(f"{float(e):.6g}" for e in v) + "]"  # noqa: E731
    name = a.out.stem
    card = [
        f"# SOAR policy card (written by training/soar/train_policy.py; see docs/soar.md)",
        f'name = "{name}"',
        f'description = "SOAR {a.mode} policy: discrete CQL (d3rlpy {d3rlpy.__version__}) Q-network, greedy action = the detector input size for the next window"',
        f'detector = {json.dumps(header["detector"])}  # the detector the records were collected with',
        f'tracker = {json.dumps(header["tracker"])}',
        "sizes = [" + ", ".join(f'"{s}"' for s in header["sizes"]) + "]",
        f"window = {header['window']}",
        "features = [" + ", ".join(f'"{f}"' for f in FEATURES) + "]",
        f"feature_min = {fmt(lo)}  # training records' range; scaled to 0..1 and clipped at run time",
        f"feature_max = {fmt(hi)}",
        'input = "input_0"  # [1, 9] float32, scaled features',
        'output = "output_0"  # [1] int64: index into sizes',
        'licence = "MIT OR Apache-2.0"',
        "",
        "[training]",
        f'command = "cd training && .venv/bin/python soar/train_policy.py --collect {" ".join(str(c) for c in a.collect)} --mode {a.mode}'
        + (f' --sizes {" ".join(a.sizes)}' if a.sizes else "") + f' --out {a.out}"',
        f"w_comp = {w_comp}",
        "reward = \"R_align + R_grad + R_corr - C_eff (training/soar/policy.py): lambda 0.5, alpha 0.75/-0.10/0.40, gamma_k 0.5/0.3/0.2, beta 0.1, discount 0.9\"",
        f"steps = {a.steps}",
        f"videos = {len(videos)}",
        f"windows = {len(refs)}",
        f"transitions = {len(x)}",
        f"trajectories_per_video = {a.per_video}",
        f"reference_actions = {np.bincount(refs, minlength=len(header['sizes'])).tolist()}  # per size, smallest first",
        f"wall_time_min = {minutes:.1f}",
        f"actions_on_training_states = {np.bincount(chosen, minlength=len(header['sizes'])).tolist()}  # per size, over the transitions' states",
        f'commit = "{commit}"',
        "",
        "[check]  # raw states of the training records and the actions d3rlpy's policy chose (tests/soar_policy.rs)",
        "states = [",
        *[f"  {fmt(s)}," for s in obs[pick]],
        "]",
        f"actions = {check_actions.tolist()}",
        "",
    ]
    a.out.with_suffix(".toml").write_text("\n".join(card))
    print(f"wrote {a.out} and its card ({minutes:.1f} min); actions on the training states: "
          f"{np.bincount(chosen, minlength=len(header['sizes'])).tolist()}")
    json.dump({"chosen": np.bincount(chosen, minlength=len(header["sizes"])).tolist()}, sys.stdout)


if __name__ == "__main__":
    main()
