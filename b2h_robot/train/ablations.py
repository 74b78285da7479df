"""The paper's ablations (its Table 2) on our data: one training budget, several rows.

Rows, each scored on speakers held out of training with the paper's keypoint error (mm) and the
realism ratios of :mod:`b2h_robot.evaluate.realism`:

- ``l1_only``: the generator trained on L1 alone (no discriminator; ``adv_every = 0``);
- ``l1_adv``: L1 + the adversarial term every third epoch (the paper's recipe), full context
  (``HandGenerator.predict_long``, the planned mode);
- ``l1_adv_image``: as ``l1_adv`` with the "body + image" input.  No hand-crop images exist here, so
  the image features are a documented **stand-in** (:func:`hand_crop_features`): what a 2D hand
  keypoint detector would report from a front camera, i.e. the ground-truth hand's 21 keypoints
  (canonical hand FK, in the forearm frame with the wrist at the origin) projected orthographically
  onto the camera's image plane (x, y; depth dropped), in units of the hand length, with Gaussian
  noise of ``noise_mm`` and a share ``drop`` of frames per hand where the "detector" misses (zeros
  plus a 0/1 visibility flag), standardised with training-split statistics.  Being derived from
  the ground truth, it is kinder than real image
  features: the row shows what the image branch can draw out of an informative visual signal, not
  what ResNet features of real video would give;
- ``stream_L<L>``: the ``l1_adv`` model run through the node's streaming inference
  (:class:`b2h_robot.node.lookahead.StreamingPredictor`) with lookahead L frames (L = 0 causal);
- ``median`` and ``nn``: the paper's two baselines, for scale.

Every trained row uses the same corpus, split, seed, epochs and model size. Training goes through
:class:`~b2h_robot.train.trainer.Trainer` (the image row through :class:`ImageFeatureTrainer`, a
subclass that only packs the features next to the arm channels); models are exported with
:func:`b2h_robot.train.export.export_checkpoint` and run by :class:`b2h_robot.model.HandGenerator`.
``benchmarks/ablations.py`` is the command line.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from b2h_robot.evaluate.dataset import NamedClip, Split, collect_clips, hands_from_6d, make_windows, resample_clip
from b2h_robot.evaluate.dataset import split_clips as _split_clips
from b2h_robot.skeleton.hand import hand_keypoints
from b2h_robot.train.nets import Discriminator, Generator, GeneratorConfig
from b2h_robot.train.trainer import TrainConfig, Trainer

__all__ = ["hand_crop_features", "IMAGE_FEATURE_DIM", "ImageFeatureTrainer", "run_ablations", "format_markdown"]

#: 2 hands x (21 keypoints x 2 image coordinates + 1 visibility flag)
IMAGE_FEATURE_DIM = 2 * (21 * 2 + 1)
HAND_LENGTH_M = 0.19  # wrist to middle fingertip of the canonical hand, roughly: the unit of the features


def hand_crop_features(
    hands_aa: np.ndarray, *, noise_mm: float = 5.0, drop: float = 0.1, seed: int = 0
) -> np.ndarray:
    """Stand-in image features ``(T, 86)`` float32 of hands ``(T, 2, 16, 3)`` (see the module doc)."""
    h = np.asarray(hands_aa, dtype=np.float64)
    if h.ndim != 4 or h.shape[1:] != (2, 16, 3):
        raise ValueError(f"hands_aa: expected shape (T, 2, 16, 3), got {h.shape}")
    if noise_mm < 0 or not 0.0 <= drop < 1.0:
        raise ValueError(f"noise_mm must be >= 0 and drop in [0, 1), got noise_mm={noise_mm}, drop={drop}")
    rng = np.random.default_rng(seed)
    kp = hand_keypoints(h)[..., :2]  # (T, 2, 21, 2): the camera looks along -Z at the body's front
    kp = kp + rng.normal(0.0, noise_mm / 1000.0, kp.shape)
    kp = kp / HAND_LENGTH_M
    seen = rng.random((h.shape[0], 2)) >= drop
    kp = kp * seen[..., None, None]
    feats = np.concatenate([kp.reshape(h.shape[0], 2, 42), seen[..., None].astype(np.float64)], axis=-1)
    return feats.reshape(h.shape[0], IMAGE_FEATURE_DIM).astype(np.float32)


class _PackedImageInput(nn.Module):
    """``(B, in_dim + F, T)`` packed batches -> ``generator(arms, image (B, T, F))``."""

    def __init__(self, generator: Generator) -> None:
        super().__init__()
        self.generator = generator
        self.in_dim = generator.config.in_dim

    def forward(self, packed: torch.Tensor) -> torch.Tensor:
        return self.generator(packed[:, : self.in_dim], packed[:, self.in_dim :].permute(0, 2, 1))


class ImageFeatureTrainer(Trainer):
    """:class:`Trainer` for the "body + image" model with the stand-in features of each window.

    The features travel as extra channels of ``train_x`` / ``val_x``, so the single-process steps
    and loop run unchanged.  They are standardised per channel with training-split statistics
    (``image_stats``, written to ``OUT/image_feature_stats.npz``; the ablation applies them to the test
    features too): raw keypoint coordinates have means far from zero, and the image branch's
    Dropout -> Linear -> BatchNorm then sees a much larger variance in training than in evaluation
    (a first run without this scored worse in eval mode than in train mode on its own training data).
    """

    def __init__(self, cfg: TrainConfig, split: Split, out_dir: str | Path, *, noise_mm: float = 5.0,
                 drop: float = 0.1) -> None:
        g_img = dataclasses.replace(cfg.generator, image_dim=IMAGE_FEATURE_DIM)
        super().__init__(dataclasses.replace(cfg, generator=dataclasses.replace(cfg.generator, image_dim=0)),
                         split, out_dir)
        self.cfg = dataclasses.replace(cfg, generator=g_img)
        self.feature_noise = {"noise_mm": noise_mm, "drop": drop}
        train_f = self._features(split.train, seed=cfg.seed)
        flat = train_f.transpose(0, 2, 1).reshape(-1, IMAGE_FEATURE_DIM)
        self.image_stats = {"mean": flat.mean(0), "std": np.maximum(flat.std(0), 1e-3)}
        np.savez(self.out / "image_feature_stats.npz", **self.image_stats)
        self.train_x = self._pack(self.train_x, train_f)
        if self.val_x is not None:
            self.val_x = self._pack(self.val_x, self._features(split.val, seed=cfg.seed + 1))
        torch.manual_seed(cfg.seed)
        self.gen_module = Generator(g_img)
        self.gen = _PackedImageInput(self.gen_module)
        self.disc = Discriminator(g_img.out_dim, dropout=g_img.dropout)
        self.g_opt = torch.optim.Adam(self.gen_module.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.d_opt = torch.optim.Adam(self.disc.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.data_description["image_features"] = dict(self.feature_noise, kind="stand-in: noisy 2D projection "
                                                       "of the ground-truth hand keypoints (no images)")

    def _features(self, clips: Sequence[NamedClip], seed: int) -> np.ndarray:
        """Raw stand-in features of the windows of ``clips`` ``(N, F, T)``."""
        _, y, _ = make_windows(clips, self.cfg.window, self.cfg.hop)
        n, t = y.shape[:2]
        feats = hand_crop_features(hands_from_6d(y.reshape(n * t, -1)), seed=seed, **self.feature_noise)
        return feats.reshape(n, t, -1).transpose(0, 2, 1)

    def _pack(self, x: np.ndarray, feats: np.ndarray) -> np.ndarray:
        s = self.image_stats
        f = (feats - s["mean"][None, :, None]) / s["std"][None, :, None]
        return np.ascontiguousarray(np.concatenate([x, f], axis=1), dtype=np.float32)

    def state(self) -> dict[str, Any]:
        packed, self.gen = self.gen, self.gen_module
        try:
            return super().state()
        finally:
            self.gen = packed

    def resume(self, path: str | Path, ck: dict[str, Any] | None = None) -> None:
        packed, self.gen = self.gen, self.gen_module
        try:
            super().resume(path, ck)
        finally:
            self.gen = packed


def _clips(paths: Sequence[str | Path], fps: float) -> list[NamedClip]:
    clips = collect_clips(paths)
    for c in clips:
        c.clip = resample_clip(c.clip, fps)
    return clips


def run_ablations(
    data: Sequence[str | Path],
    out_dir: str | Path,
    *,
    test_speakers: Sequence[str],
    cfg: TrainConfig,
    lookaheads: Sequence[int] = (0, 8),
    stream_rate_hz: float = 30.0,
    rows: Sequence[str] = ("l1_only", "l1_adv", "l1_adv_image"),
    log=print,
) -> dict[str, Any]:
    """Train the rows' models on ``data`` minus ``test_speakers`` and score everything on those speakers."""
    from b2h_robot.evaluate.baselines import MedianHandPose, NearestNeighbourSegments
    from b2h_robot.evaluate.report import EvalReport, evaluate
    from b2h_robot.model import HandGenerator
    from b2h_robot.node.lookahead import StreamingPredictor
    from b2h_robot.train.export import export_checkpoint

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    clips = _clips(data, cfg.fps)
    split = _split_clips(clips, val_fraction=0.3, test_groups=list(test_speakers), seed=cfg.seed)
    if not split.test:
        raise ValueError(f"test_speakers {list(test_speakers)}: no held-out clips")
    log(f"train {len(split.train)} clips, val {len(split.val)}, held out {len(split.test)} ({split.groups('test')})")
    trained: dict[str, dict[str, Any]] = {}
    for row in rows:
        if row not in ("l1_only", "l1_adv", "l1_adv_image"):
            raise ValueError(f"rows: unknown row {row!r}; expected l1_only, l1_adv, l1_adv_image")
        rcfg = dataclasses.replace(cfg, adv_every=0 if row == "l1_only" else cfg.adv_every)
        run_dir = out / row
        onnx = run_dir / "model.onnx"
        if onnx.is_file() and (run_dir / "summary.json").is_file():
            log(f"{row}: reusing {onnx}")
            trained[row] = json.loads((run_dir / "summary.json").read_text())
            continue
        t0 = time.perf_counter()
        tr = ImageFeatureTrainer(rcfg, split, run_dir) if row == "l1_adv_image" else Trainer(rcfg, split, run_dir)
        log(f"{row}: {len(tr.train_x)} training windows, {rcfg.epochs} epochs, adv_every={rcfg.adv_every}")
        summary = tr.fit()
        export_checkpoint(run_dir / "best.pt", onnx)
        summary["wall_s"] = round(time.perf_counter() - t0, 1)
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
        trained[row] = summary
        best = summary["best_val_l1"]
        log(f"{row}: trained in {summary['wall_s']:.0f} s, best val L1 "
            f"{'none (nothing validated)' if best is None else format(best, '.4f')}")

    results: list = []
    for nc in split.test:  # one evaluation per clip: the image row needs that clip's features
        preds: dict[str, Any] = {}
        for row in rows:
            gen = HandGenerator(out / row / "model.onnx")
            if row == "l1_adv_image":
                st = np.load(out / row / "image_feature_stats.npz")
                feats = (hand_crop_features(nc.clip.hands, seed=cfg.seed + 2, noise_mm=5.0, drop=0.1) - st["mean"])
                feats = (feats / st["std"]).astype(np.float32)
                preds[row] = lambda a, g=gen, f=feats: g.predict_long(a, image_features=f)
            else:
                preds[row] = gen.predict_long
            if row == "l1_adv":
                for L in lookaheads:
                    preds[f"stream_L{L}"] = StreamingPredictor(gen, int(L), rate_hz=stream_rate_hz)
        results.append(preds)
    median = MedianHandPose.from_clips(split.test)  # as `b2h-robot eval`: the median pose of the evaluated clips
    nn_pred = NearestNeighbourSegments(split.train, segment_frames=32)
    clip_results = []
    t0 = time.perf_counter()
    for nc, preds in zip(split.test, results, strict=True):
        preds = dict(preds, median=median, nn=nn_pred)
        clip_results += evaluate([nc], preds).clips
    names = list(results[0]) + ["median", "nn"]
    report = EvalReport(predictors=names, clips=clip_results)
    d = report.to_dict()
    log(f"evaluated {len(split.test)} held-out clips in {time.perf_counter() - t0:.0f} s")
    table = []
    for name in names:
        r = d["realism"][name]
        table.append({
            "row": name,
            "keypoint_mm": d[f"{name}_mm"],
            "speed_ratio": r["speed_ratio"],
            "finger_speed_ratio": r["finger_speed_ratio"],
            "jerk_ratio": r["jerk_ratio"],
            "finger_jerk_ratio": r["finger_jerk_ratio"],
            "out_of_range_pct": r["out_of_range_pct"],
            "high_freq_pct": r["high_freq_pct"],
        })
    result = {
        "table": table,
        "gt_out_of_range_pct": d["gt_out_of_range_pct"],
        "gt_high_freq_pct": d["gt_high_freq_pct"],
        "held_out": {"speakers": split.groups("test"), "clips": len(split.test), "frames": d["frames"]},
        "train": {"speakers": split.groups("train"), "clips": len(split.train), "val_clips": len(split.val)},
        "config": cfg.to_dict(),
        "trained": trained,
        "lookaheads": list(lookaheads),
        "stream_rate_hz": stream_rate_hz,
        "image_features": {"dim": IMAGE_FEATURE_DIM, "noise_mm": 5.0, "drop": 0.1},
    }
    (out / "ablations.json").write_text(json.dumps(result, indent=1))
    return result


ROW_LABELS = {
    "l1_only": "L1 only (no discriminator), body, full context",
    "l1_adv": "L1 + adversarial (paper), body, full context",
    "l1_adv_image": "L1 + adversarial, body + image stand-in, full context",
    "median": "baseline: median hand pose",
    "nn": "baseline: nearest-neighbour segments",
}


def format_markdown(result: dict[str, Any]) -> str:
    """The ablation table as Markdown."""
    def f(v: float | None, nd: int = 2) -> str:
        return "n/a" if v is None else f"{v:.{nd}f}"

    lines = [
        "| row | keypoint error (mm) | speed ratio | jerk ratio | finger speed ratio | finger jerk ratio "
        "| finger motion power at 13.5-15 Hz (%) | frames out of range (%) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in result["table"]:
        name = r["row"]
        label = ROW_LABELS.get(name)
        if label is None and name.startswith("stream_L"):
            L = int(name[len("stream_L"):])
            label = f"L1 + adversarial, body, streaming {'causal (L = 0)' if L == 0 else f'lookahead L = {L}'}"
        lines.append(
            f"| {label or name} | {f(r['keypoint_mm'])} | {f(r['speed_ratio'])} | {f(r['jerk_ratio'])} "
            f"| {f(r['finger_speed_ratio'])} | {f(r['finger_jerk_ratio'])} | {f(r.get('high_freq_pct'), 1)} "
            f"| {f(r['out_of_range_pct'], 1)} |"
        )
    lines.append(f"| ground truth | 0 | 1 | 1 | 1 | 1 | {f(result.get('gt_high_freq_pct'), 1)} "
                 f"| {f(result['gt_out_of_range_pct'], 1)} |")
    return "\n".join(lines)


def _main_log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def default_config(epochs: int, size: int, seed: int, threads: int) -> TrainConfig:
    return TrainConfig(epochs=epochs, seed=seed, threads=threads, generator=GeneratorConfig(size=size))
