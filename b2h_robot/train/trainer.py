"""Training loop of the Body2Hands generator (CPU is enough).

The paper's recipe: windows of 64 frames with an overlap of 32, standardisation from the training
split, L1 to the ground truth, the adversarial term (least-squares GAN on the temporal deltas of the
hand sequence) on every third epoch, Adam with learning rate 1e-4, batch 128.

On an adversarial epoch every batch first updates the discriminator (real deltas -> 1, generated
deltas -> 0) and then the generator with ``L1 + adv_weight * (D(deltas(G(x))) - 1)^2``, gradients
flowing through the frozen discriminator; the other epochs train the generator on L1 alone.  (The
public code computes the adversarial term from a detached score, so it adds no gradient there; we
apply it as the paper describes.)

``out/last.pt`` is written after every epoch (everything needed to resume exactly: weights,
optimisers, RNG states, history) and ``out/best.pt`` whenever the validation L1 improves;
``out/train_log.jsonl`` gets one line per epoch.  Each checkpoint also carries the
out-of-distribution statistics of the training windows (``ood``, :meth:`Trainer.fit_ood`), which
the export writes into the model file (``b2h.ood``).
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from b2h_robot.evaluate.dataset import NamedClip, Split, describe, make_windows, resample_clip, standardisation
from b2h_robot.formats.clip import Clip, fps_problem
from b2h_robot.model.ood import OodStats, fit_ood_stats
from b2h_robot.progress import progress
from b2h_robot.skeleton import arm_input as arm_input_mod
from b2h_robot.skeleton.body import mirror_arms
from b2h_robot.skeleton.hand import mirror_hands
from b2h_robot.train.args import tempo_factor_ok
from b2h_robot.train.nets import Discriminator, Generator, GeneratorConfig, StandardisedGenerator, temporal_deltas
from b2h_robot.train.torch_io import load_weights_only

CHECKPOINT_FORMAT = "b2h-train-checkpoint-v1"
OOD_MAX_WINDOWS = 20000  # the OOD statistics use at most this many windows of each split (seeded subset)


class TrainingFailed(Exception):
    """A training run that failed while running, not because of its input (a loss that diverged, a checkpoint that
    cannot be written): ``b2h-robot train`` and the distributed entry report it in one line with exit status 1."""


class TrainingDiverged(TrainingFailed):
    """A training or validation loss that is not finite (NaN or infinite): the run stops there, without writing the
    epoch's checkpoints, so ``last.pt`` stays the last finite epoch.  Not a user-input error: the command reports it
    as a failure while running (exit status 1)."""


@dataclass
class TrainConfig:
    epochs: int = 30
    batch_size: int = 128
    lr: float = 1e-4
    weight_decay: float = 1e-5  # as the public code
    adv_weight: float = 0.1
    adv_every: int = 3  # every third epoch is adversarial (epochs 3, 6, 9, ... counting from 1)
    seed: int = 0
    threads: int = 2
    window: int = 64
    hop: int = 32
    fps: float = 30.0
    max_steps_per_epoch: int | None = None
    time_budget_s: float | None = None  # stop after the epoch that crosses this wall-clock budget
    # the network's arm input (b2h_robot.skeleton.arm_input); generator.in_dim must match it
    arm_input: str = arm_input_mod.DEFAULT
    # weight of an L1 term on the temporal deltas (velocity) of the standardised hands (0 = off)
    vel_weight: float = 0.0
    # weight of an L1 term between the output's and the target's motion: per channel, the batch's mean absolute
    # frame-to-frame change (a moment, not a frame-by-frame match; also on the short windows' tail, 0 = off)
    speed_weight: float = 0.0
    # add the left-right mirror image of every training clip (skeleton.body.mirror_arms / hand.mirror_hands)
    mirror: bool = False
    # add a copy of every training clip (and of its mirror image) played this many times faster or slower (e.g.
    # (1.5,): arms and hands alike, resampled back to fps), so that arms faster than the corpus's are seen in training
    tempo: tuple[float, ...] = ()
    # standard deviation (in standardised input units) of a random offset added to every input channel of a training
    # window, constant over the window (0 = off): another rig's or person's resting posture, which the model should
    # not read as a gesture (a fresh draw per window and step, seeded by seed, epoch and step)
    input_offset_std: float = 0.0
    # the reconstruction term on the standardised 6D hands: "l1" (the paper's: a per-channel conditional median) or
    # "l2" (mean squared error: the conditional mean, which hedges between the shapes an arm motion may come with);
    # validation and the logged "l1" stay L1 either way
    recon_loss: str = "l1"
    # knowledge distillation: checkpoints (.pt) whose outputs on the training windows (their mean raw 6D, when
    # more than one: an ensemble of teachers) are the training targets instead of the ground truth (a student
    # learns the teachers' function); empty = off; validation and checkpoint selection stay on the ground truth
    # of the validation split
    teacher: tuple[str, ...] = ()
    # with a teacher: also distil on windows of this many frames (0 = off), the teacher's own outputs on those
    # short windows as the targets, so that the student copies the teacher in the regime the streaming node runs
    # it (32-frame windows, the last frames read); every step then adds an L1 term on a batch of short windows
    teacher_window: int = 0
    # with teacher_window: the short windows' L1 counts only their last this many frames (0 = all), the frames the
    # streaming node reads (its lookahead + 2)
    teacher_tail: int = 0
    # with teacher_window: distil the stream itself (0 = off): sequences of this many windows one frame apart,
    # the loss on the one frame of each that the streaming node emits (window end - stream_lookahead), values and
    # frame-to-frame changes (weight stream_delta_weight), i.e. on the hands a robot shows, against the teacher's
    teacher_stream: int = 0
    stream_lookahead: int = 4  # the node's default lookahead (frames)
    stream_delta_weight: float = 5.0
    # an exponential moving average of the generator's weights over its updates (0 = off): after each update
    # average = ema_decay * average + (1 - ema_decay) * weights (BatchNorm statistics copied); validation, best.pt's
    # selection, the teacher's outputs and the export then use the average (``generator_ema`` in the checkpoints)
    ema_decay: float = 0.0
    # generator.in_dim is derived: it is set to the channel count of arm_input
    generator: GeneratorConfig = field(default_factory=GeneratorConfig)

    def __post_init__(self) -> None:
        self.tempo = tuple(float(v) for v in self.tempo)
        for v in self.tempo:
            if not tempo_factor_ok(v):
                raise ValueError(f"tempo={self.tempo!r}: expected factors from 0.25 to 4 other than 1 "
                                 "(1 is the clip itself)")
        fps_wrong = fps_problem(self.fps)  # the one frame-rate rule (1 to 1000 fps), as --fps and clip files
        if fps_wrong is not None:
            raise ValueError(f"fps {fps_wrong}")
        for name, low, strict in (("lr", 0.0, True), ("adv_weight", 0.0, False)):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and (v > low if strict else v >= low)):
                raise ValueError(f"{name}={v!r}: expected a finite number {'>' if strict else '>='} {low:g}")
        if not (isinstance(self.batch_size, int) and self.batch_size >= 1):
            raise ValueError(f"batch_size={self.batch_size!r}: expected an integer >= 1")
        if self.recon_loss not in ("l1", "l2"):
            raise ValueError(f"recon_loss={self.recon_loss!r}: expected 'l1' or 'l2'")
        for name in ("vel_weight", "speed_weight", "stream_delta_weight", "input_offset_std"):
            w = getattr(self, name)
            if not (isinstance(w, int | float) and np.isfinite(w) and w >= 0):
                raise ValueError(f"{name}={w!r}: expected a finite number >= 0 (0 = off)")
        if not (isinstance(self.ema_decay, int | float) and 0.0 <= self.ema_decay < 1.0):
            raise ValueError(f"ema_decay={self.ema_decay!r}: expected a number from 0 (off) to below 1, e.g. 0.997")
        if self.teacher_window:
            if not self.teacher:
                raise ValueError(f"teacher_window={self.teacher_window}: short-window distillation needs a teacher")
            if not (8 <= self.teacher_window < self.window and self.teacher_window % 4 == 0):
                raise ValueError(
                    f"teacher_window={self.teacher_window}: expected a multiple of 4 from 8 to {self.window - 4} "
                    f"(shorter than the training window of {self.window} frames)"
                )
        if self.teacher_tail and not (0 < self.teacher_tail <= self.teacher_window):
            raise ValueError(
                f"teacher_tail={self.teacher_tail}: expected 1 to teacher_window ({self.teacher_window}) frames "
                "(it weights the last frames of the short distillation windows)"
            )
        if self.teacher_stream:
            if not self.teacher_window or self.teacher_tail:
                raise ValueError(
                    f"teacher_stream={self.teacher_stream}: needs teacher_window (the streaming window) and no "
                    f"teacher_tail (got teacher_window={self.teacher_window}, teacher_tail={self.teacher_tail})"
                )
            if not 2 <= self.teacher_stream <= 64:
                raise ValueError(f"teacher_stream={self.teacher_stream}: expected 2 to 64 consecutive windows")
            if not 0 <= self.stream_lookahead < self.teacher_window - 1:
                raise ValueError(
                    f"stream_lookahead={self.stream_lookahead}: expected 0 to {self.teacher_window - 2} frames"
                )
        want = arm_input_mod.input_dim(self.arm_input)
        if self.generator.in_dim != want:
            self.generator = replace(self.generator, in_dim=want)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["generator"] = self.generator.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        """From :meth:`to_dict`; configs written before ``arm_input`` existed used ``local6d-v1``."""
        d = dict(d)
        d.setdefault("arm_input", arm_input_mod.LEGACY)
        d.setdefault("teacher_window", 0)
        d.setdefault("teacher_tail", 0)
        d.setdefault("speed_weight", 0.0)
        d.setdefault("teacher_stream", 0)
        d.setdefault("stream_lookahead", 4)
        d.setdefault("stream_delta_weight", 5.0)
        d.setdefault("input_offset_std", 0.0)
        d.setdefault("recon_loss", "l1")
        d.setdefault("ema_decay", 0.0)
        d["tempo"] = tuple(d.get("tempo", ()))
        teacher = d.get("teacher")  # one path or None before ensembles of teachers existed
        d["teacher"] = () if teacher is None else (teacher,) if isinstance(teacher, str) else tuple(teacher)
        d["generator"] = GeneratorConfig.from_dict(d["generator"])
        return cls(**d)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class Trainer:
    """``teacher``: the ensemble of ``cfg.teacher``'s checkpoints, already read and checked by the caller
    (:func:`b2h_robot.train.run_checks.check_checkpoints`, so that a file is read once); None: read here."""

    def __init__(self, cfg: TrainConfig, split: Split, out_dir: str | Path, *,
                 teacher: TeacherEnsemble | None = None) -> None:  # fmt: skip
        if teacher is not None and not cfg.teacher:
            raise ValueError("teacher=: an ensemble was given but the config names no teacher checkpoint (teacher=())")
        if cfg.generator.image_dim:
            raise ValueError(
                f"generator.image_dim={cfg.generator.image_dim}: training the body + image model needs per-frame "
                "hand-crop features, which no clip reader provides; the architecture, export and runtime support "
                "them, this training loop does not"
            )
        self.cfg = cfg
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        torch.set_num_threads(max(1, cfg.threads))
        torch.manual_seed(cfg.seed)
        self.split = split
        self.device = torch.device("cpu")  # batches go here (a subclass may train on a GPU)
        self.short_x = self.short_y = None  # short windows with the teacher's outputs on them (teacher_window)
        self._teacher = teacher
        self._prepare_data(split)
        g = cfg.generator
        if self.train_x.shape[1] != g.in_dim or self.train_y.shape[1] != g.out_dim:
            dims = f"{self.train_x.shape[1]}->{self.train_y.shape[1]}"
            raise ValueError(f"data dims {dims} != model dims {g.in_dim}->{g.out_dim}")
        self.gen = Generator(g)
        self.disc = Discriminator(g.out_dim, dropout=g.dropout)
        self.ema: Generator | None = self._ema_copy() if cfg.ema_decay > 0 else None
        self.g_opt = torch.optim.Adam(self.gen.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.d_opt = torch.optim.Adam(self.disc.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.epoch = 0  # epochs completed
        self.best_val = float("inf")
        self.history: list[dict[str, Any]] = []
        self.train_seconds = 0.0
        self.data_description = {
            "train": describe(split.train),
            "val": describe(split.val),
            "test_groups_held_out": split.groups("test"),
        }
        if split.sources:  # datasets read from their official layouts: name, licence, the split used
            from b2h_robot.train.data_sources import write_split_file

            self.data_description["datasets"] = split.sources
            write_split_file(self.out, split.sources)
        self.ood: OodStats = self.fit_ood()

    # -- data -------------------------------------------------------------------------------------

    def _prepare_data(self, split: Split) -> None:
        """Set ``stats``, ``train_x/_y``, ``val_x/_y`` (standardised, ``(N, C, T)``; anything with
        ``len``, ``shape`` and numpy-style indexing, so a subclass may load them lazily)."""
        cfg = self.cfg
        train = list(split.train) + ([mirrored(c) for c in split.train] if cfg.mirror else [])
        train += [played_at(c, f, cfg.fps) for f in cfg.tempo for c in train]
        x, y, _ = make_windows(train, cfg.window, cfg.hop, cfg.arm_input)
        self.stats = standardisation(x, y)
        teacher = self._teacher
        if teacher is None and cfg.teacher:
            teacher = load_teachers(cfg.teacher, cfg.arm_input, x.shape[-1], cfg.fps)
        self._teacher = None  # used once, here: its networks are not kept for the run
        if teacher is not None:
            y = teacher_outputs(teacher, x)
        self.train_x, self.train_y = self._standardise(x, y)
        if cfg.teacher_stream:
            seg, _, _ = make_windows(train, cfg.teacher_window + cfg.teacher_stream - 1, cfg.teacher_window,
                                     cfg.arm_input)  # fmt: skip
            read = cfg.teacher_window - 1 - cfg.stream_lookahead
            self.short_x, self.short_y = self._standardise(seg, teacher_stream_outputs(teacher, seg,
                                                                                         cfg.teacher_window, read))
        elif cfg.teacher_window:
            sx, _, _ = make_windows(train, cfg.teacher_window, cfg.teacher_window // 2, cfg.arm_input)
            self.short_x, self.short_y = self._standardise(sx, teacher_outputs(teacher, sx))
        if split.val:
            vx, vy, _ = make_windows(split.val, cfg.window, cfg.hop, cfg.arm_input)
            self.val_x, self.val_y = self._standardise(vx, vy)
        else:
            self.val_x = self.val_y = None

    def _standardise(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = self.stats
        xs = ((x - s["mean_x"]) / s["std_x"]).transpose(0, 2, 1)
        ys = ((y - s["mean_y"]) / s["std_y"]).transpose(0, 2, 1)
        return np.ascontiguousarray(xs, dtype=np.float32), np.ascontiguousarray(ys, dtype=np.float32)

    def fit_ood(self) -> OodStats:
        """Out-of-distribution statistics of the network input (:mod:`b2h_robot.model.ood`).

        Fitted on the standardised training windows exactly as the network sees them (``train_x``,
        any channel count) and calibrated on the validation windows (held-out clips of the training
        speakers) when there are any; at most :data:`OOD_MAX_WINDOWS` of each (seeded subset).
        """

        def windows(a: Any, seed: int) -> np.ndarray:
            n = len(a)
            idx = np.arange(n)
            if n > OOD_MAX_WINDOWS:
                idx = np.sort(np.random.default_rng(seed).choice(n, OOD_MAX_WINDOWS, replace=False))
            return np.asarray(a[idx], dtype=np.float64).transpose(0, 2, 1)  # (N, C, T) -> (N, T, C)

        z_val = windows(self.val_x, 2) if self.val_x is not None and len(self.val_x) else None
        return fit_ood_stats(
            windows(self.train_x, 1),
            self.stats["mean_x"],
            self.stats["std_x"],
            z_calibration=z_val,
            calibration="validation split" if z_val is not None else None,
        )

    def _batches(self, epoch: int) -> list[np.ndarray]:
        n, b = len(self.train_x), self.cfg.batch_size
        order = np.random.default_rng(self.cfg.seed * 100003 + epoch).permutation(n)
        batches = [order[i : i + b] for i in range(0, n - b + 1, b)] or [order]
        if self.cfg.max_steps_per_epoch is not None:
            batches = batches[: self.cfg.max_steps_per_epoch]
        return batches

    def _short_batches(self, epoch: int, count: int) -> list[np.ndarray] | None:
        """``count`` batches of short windows for this epoch (a seeded permutation, cycled), or None."""
        if self.short_x is None:
            return None
        per = self.cfg.teacher_stream or 1  # a stream sequence is that many windows
        n, b = len(self.short_x), min(max(1, self.cfg.batch_size // per), len(self.short_x))
        order = np.random.default_rng(self.cfg.seed * 100003 + epoch + 7919).permutation(n)
        order = np.resize(order, count * b)
        return [order[i * b : (i + 1) * b] for i in range(count)]

    # -- steps ------------------------------------------------------------------------------------

    def generator_step(
        self, x: torch.Tensor, y: torch.Tensor, adversarial: bool,
        short: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> dict[str, float]:
        """One generator update; ``short`` (a batch of short windows and the teacher's outputs on them) adds
        its L1 term with weight 1 (``teacher_window``)."""
        self.gen.train()
        out = self.gen(x)
        l1 = nn.functional.l1_loss(out, y)
        if self.cfg.recon_loss == "l2":
            loss = nn.functional.mse_loss(out, y)
            logs = {"l1": l1.item(), "l2": loss.item()}
        else:
            loss = l1
            logs = {"l1": l1.item()}
        short_out = None
        if short is not None and self.cfg.teacher_stream:
            short_out, short_y = self.streamed(short[0]), short[1]
            l1_stream = nn.functional.l1_loss(short_out, short_y)
            d_stream = nn.functional.l1_loss(temporal_deltas(short_out), temporal_deltas(short_y))
            loss = loss + l1_stream + self.cfg.stream_delta_weight * d_stream
            logs["l1_stream"], logs["delta_stream"] = l1_stream.item(), d_stream.item()
        elif short is not None:
            tail = self.cfg.teacher_tail or short[1].shape[-1]
            short_out, short_y = self.gen(short[0])[..., -tail:], short[1][..., -tail:]
            l1_short = nn.functional.l1_loss(short_out, short_y)
            loss = loss + l1_short
            logs["l1_short"] = l1_short.item()
        if self.cfg.speed_weight > 0:
            speed = motion_gap(out, y)
            if short_out is not None and short_out.shape[-1] > 1:
                speed = speed + motion_gap(short_out, short_y)
            loss = loss + self.cfg.speed_weight * speed
            logs["speed_gap"] = speed.item()
        if self.cfg.vel_weight > 0:
            vel = nn.functional.l1_loss(temporal_deltas(out), temporal_deltas(y))
            loss = loss + self.cfg.vel_weight * vel
            logs["vel_l1"] = vel.item()
        if adversarial:
            self.disc.eval()
            for p in self.disc.parameters():
                p.requires_grad_(False)
            score = self.disc(temporal_deltas(out))
            adv = nn.functional.mse_loss(score, torch.ones_like(score))
            for p in self.disc.parameters():
                p.requires_grad_(True)
            loss = loss + self.cfg.adv_weight * adv
            logs["g_adv"] = adv.item()
        self.g_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.g_opt.step()
        if self.ema is not None:
            self._update_ema()
        return logs

    def _ema_copy(self) -> Generator:
        """A frozen copy of the generator's current weights, the start of the average (``ema_decay``)."""
        ema = copy.deepcopy(self.gen)
        for p in ema.parameters():
            p.requires_grad_(False)
        return ema.eval()

    def _update_ema(self) -> None:
        d = self.cfg.ema_decay
        with torch.no_grad():
            for pa, p in zip(self.ema.parameters(), self.gen.parameters(), strict=True):
                pa.mul_(d).add_(p.detach(), alpha=1.0 - d)
            for ba, b in zip(self.ema.buffers(), self.gen.buffers(), strict=True):
                ba.copy_(b)

    @property
    def exported_generator(self) -> Generator:
        """The weights validation, best.pt's selection and the export use: the average with ``ema_decay``."""
        return self.gen if self.ema is None else self.ema

    def streamed(self, seg: torch.Tensor) -> torch.Tensor:
        """The frames the streaming node would emit from this network for standardised input segments ``seg``
        ``(B, C, W + K - 1)``: the K windows of W frames one frame apart, each read at ``W - 1 - stream_lookahead``,
        as ``(B, out_dim, K)`` (``teacher_stream``).

        The network runs in eval mode here, as the node runs it (BatchNorm with its running statistics, no
        dropout); gradients still flow.  In train mode the batch statistics of K nearly identical windows would
        be nothing like the running ones, and would pollute them."""
        w, k = self.cfg.teacher_window, self.cfg.teacher_stream
        b, c = seg.shape[:2]
        wins = seg.unfold(2, w, 1).permute(0, 2, 1, 3).reshape(b * k, c, w)  # (B*K, C, W), window j starts at j
        was_training = self.gen.training
        self.gen.eval()
        try:
            out = self.gen(wins)[:, :, w - 1 - self.cfg.stream_lookahead]
        finally:
            self.gen.train(was_training)
        return out.reshape(b, k, -1).transpose(1, 2)

    def discriminator_step(self, x: torch.Tensor, y: torch.Tensor) -> dict[str, float]:
        self.gen.eval()
        with torch.no_grad():
            fake = self.gen(x)
        self.disc.train()
        fs = self.disc(temporal_deltas(fake))
        rs = self.disc(temporal_deltas(y))
        loss = nn.functional.mse_loss(fs, torch.zeros_like(fs)) + nn.functional.mse_loss(rs, torch.ones_like(rs))
        self.d_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.d_opt.step()
        return {"d": loss.item()}

    def validate(self) -> float | None:
        if self.val_x is None or len(self.val_x) == 0:
            return None
        net = self.exported_generator
        net.eval()
        total, n = 0.0, 0
        with torch.no_grad():
            for i in range(0, len(self.val_x), 256):
                x = torch.from_numpy(self.val_x[i : i + 256]).to(self.device)
                y = torch.from_numpy(self.val_y[i : i + 256]).to(self.device)
                total += float(nn.functional.l1_loss(net(x), y, reduction="sum"))
                n += y.numel()
        return total / n

    def run_epoch(self) -> dict[str, Any]:
        epoch = self.epoch + 1
        adversarial = self.cfg.adv_every > 0 and epoch % self.cfg.adv_every == 0
        t0 = time.perf_counter()
        sums: dict[str, float] = {}
        count = 0

        def postfix() -> dict[str, str]:
            return {k: f"{v / max(count, 1):.4f}" for k, v in sums.items()}

        batches = self._batches(epoch)
        short_batches = self._short_batches(epoch, len(batches))
        kind = "adv" if adversarial else "L1"
        desc = f"epoch {epoch}/{self.cfg.epochs} ({kind})"
        for step, bi in enumerate(progress(batches, total=len(batches), desc=desc, postfix=postfix)):
            xb = self.train_x[bi]
            if self.cfg.input_offset_std > 0:
                rng = np.random.default_rng([self.cfg.seed, epoch, step, 0x0FF5])
                offset = rng.normal(0.0, self.cfg.input_offset_std, (xb.shape[0], xb.shape[1], 1))
                xb = (xb + offset).astype(np.float32)
            x = torch.from_numpy(xb).to(self.device)
            y = torch.from_numpy(self.train_y[bi]).to(self.device)
            short = None
            if short_batches is not None:
                si = short_batches[step]
                short = (torch.from_numpy(self.short_x[si]).to(self.device),
                         torch.from_numpy(self.short_y[si]).to(self.device))
            logs = {}
            if adversarial:
                logs.update(self.discriminator_step(x, y))
            logs.update(self.generator_step(x, y, adversarial, short))
            bad = {k: v for k, v in logs.items() if not math.isfinite(v)}
            if bad:
                raise TrainingDiverged(self._diverged(epoch, f"step {step + 1}: the training loss", bad))
            for k, v in logs.items():
                sums[k] = sums.get(k, 0.0) + v
            count += 1
        val = self.validate()
        if val is not None and not math.isfinite(val):
            raise TrainingDiverged(self._diverged(epoch, "the validation loss", {"val_l1": val}))
        dt = time.perf_counter() - t0
        self.train_seconds += dt
        self.epoch = epoch
        rec = {"epoch": epoch, "adversarial": adversarial, "steps": count, "seconds": round(dt, 2)}
        rec.update({f"train_{k}": v / max(count, 1) for k, v in sums.items()})
        rec["val_l1"] = val
        self.history.append(rec)
        improved = val is not None and val < self.best_val
        if improved:
            self.best_val = val
        self.save(self.out / "last.pt")
        if improved or val is None:
            self.save(self.out / "best.pt")
        with open(self.out / "train_log.jsonl", "a") as f:
            f.write(json.dumps(rec) + "\n")
        _log(
            f"epoch {epoch}: "
            + ", ".join(f"{k}={v:.4f}" for k, v in rec.items() if isinstance(v, float))
            + (" (best)" if improved else "")
        )
        return rec

    def _diverged(self, epoch: int, what: str, bad: dict[str, float]) -> str:
        """The message of :class:`TrainingDiverged`: where, which terms, and what the run folder still holds."""
        terms = ", ".join(f"{k}={v}" for k, v in bad.items())
        if self.epoch > 0:
            kept = f"{self.out / 'last.pt'} still holds epoch {self.epoch}, the last finite one"
        else:
            kept = "no epoch finished, so no checkpoint was written"
        return (f"epoch {epoch}, {what} is not finite ({terms}); training stopped: {kept} (a lower learning rate or "
                "adversarial weight may help)")

    def fit(self) -> dict[str, Any]:
        start = time.perf_counter()
        start_train_s = self.train_seconds
        while self.epoch < self.cfg.epochs:
            self.run_epoch()
            if self.cfg.time_budget_s is not None and time.perf_counter() - start >= self.cfg.time_budget_s:
                _log(f"time budget of {self.cfg.time_budget_s:.0f} s reached after epoch {self.epoch}; stopping")
                break
        summary: dict[str, Any] = {
            "epochs": self.epoch,
            "best_val_l1": self.best_val if math.isfinite(self.best_val) else None,  # strict JSON: null, never Infinity
            "train_seconds": self.train_seconds,
            "this_run_seconds": self.train_seconds - start_train_s,
        }
        if summary["best_val_l1"] is None:
            summary["best_val_l1_note"] = (
                "nothing was validated: the split has no validation windows (no validation clip, e.g. "
                "--val-fraction 0 or too few clips), so best.pt is the last epoch"
            )
        return summary

    # -- checkpoints ------------------------------------------------------------------------------

    def standardised_model(self) -> StandardisedGenerator:
        s = {k: torch.from_numpy(v) for k, v in self.stats.items()}
        net = self.exported_generator
        return StandardisedGenerator(net, s["mean_x"], s["std_x"], s["mean_y"], s["std_y"]).eval()

    def state(self) -> dict[str, Any]:
        st = {
            "format": CHECKPOINT_FORMAT,
            "epoch": self.epoch,
            "config": self.cfg.to_dict(),
            "generator": self.gen.state_dict(),
            "discriminator": self.disc.state_dict(),
            "g_optimizer": self.g_opt.state_dict(),
            "d_optimizer": self.d_opt.state_dict(),
            "stats": {k: torch.from_numpy(v) for k, v in self.stats.items()},
            "best_val": self.best_val,
            "history": self.history,
            "train_seconds": self.train_seconds,
            "torch_rng": torch.get_rng_state(),
            "data": self.data_description,
            "ood": self.ood.to_dict(),
        }
        if self.ema is not None:
            st["generator_ema"] = self.ema.state_dict()
        return st

    def save(self, path: Path) -> None:
        """Write the checkpoint to ``path`` through ``path.tmp`` (the old ``path`` stays whole until the new one is);
        a write that fails or is interrupted removes the partial ``.tmp`` again.  torch's writer reports a short write
        (a full disk, a file size limit) as a RuntimeError: it is raised as the OSError it is."""
        state = self.state()
        tmp = path.with_name(path.name + ".tmp")
        try:
            try:
                torch.save(state, tmp)
            except RuntimeError as e:
                raise OSError(f"{path}: the checkpoint could not be written, the disk full or a file size limit? "
                              f"(torch.save: {str(e).strip()})") from e
            tmp.replace(path)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
            raise

    def resume(self, path: str | Path, ck: dict[str, Any] | None = None) -> None:
        """Continue the run of checkpoint ``path``; ``ck``: its contents when the caller has read them already
        (:func:`~b2h_robot.train.run_checks.check_checkpoints`), else read here."""
        if ck is None:
            ck = load_checkpoint(path)
        check_resumable(ck, self.cfg, path)
        self.gen.load_state_dict(ck["generator"])
        self.disc.load_state_dict(ck["discriminator"])
        if self.ema is not None:
            self.ema.load_state_dict(ck["generator_ema"])
        self.g_opt.load_state_dict(ck["g_optimizer"])
        self.d_opt.load_state_dict(ck["d_optimizer"])
        # the optimisers' saved state carries the old run's learning rate: this run's --lr applies (it is the one
        # recorded in this run's config), named when it differs
        saved_lr = float(self.g_opt.param_groups[0]["lr"])
        for opt in (self.g_opt, self.d_opt):
            for group in opt.param_groups:
                group["lr"] = self.cfg.lr
        if not math.isclose(saved_lr, self.cfg.lr, rel_tol=1e-12):
            _log(f"note: --resume {path}: learning rate {self.cfg.lr:g} (--lr) from here on; the run was trained at "
                 f"{saved_lr:g}")
        saved = {k: v.numpy() for k, v in ck["stats"].items()}
        for k, v in saved.items():
            if not np.allclose(v, self.stats[k], atol=1e-5):
                raise ValueError(f"{path}: standardisation '{k}' differs from this data's training split; same --data?")
        self.epoch = int(ck["epoch"])
        self.best_val = float(ck["best_val"])
        self.history = list(ck["history"])
        self.train_seconds = float(ck["train_seconds"])
        torch.set_rng_state(ck["torch_rng"])
        _log(f"resumed from {path} after epoch {self.epoch}")

    def init_from(self, path: str | Path, ck: dict[str, Any] | None = None) -> dict[str, Any]:
        """Start this run from another run's generator and discriminator weights (fine-tuning).

        Unlike :meth:`resume` this is a new run: the standardisation stays the one computed from
        *this* run's training split (the exported graph embeds these statistics, so they must be
        the ones the weights are trained under; the fine-tuning adapts the first layers to the small
        shift), the optimisers start fresh, the epoch count, best validation loss and history start
        at zero.  The validation L1 of the initial weights on this split is logged and recorded in
        the checkpoint's data description (``init_from``) together with the source run's epochs and
        training time, so exported metadata says where the weights came from.  ``ck``: the checkpoint's contents
        when the caller has read them already (as :meth:`resume`), else read here.
        """
        if ck is None:
            ck = load_checkpoint(path)
        check_init_compatible(ck, self.cfg, path)
        self.gen.load_state_dict(exported_weights(ck))
        self.disc.load_state_dict(ck["discriminator"])
        if self.ema is not None:
            self.ema = self._ema_copy()  # the average starts at the initial weights
        old = {k: v.numpy() for k, v in ck["stats"].items()}
        shift = {k: float(np.max(np.abs(old[k] - self.stats[k]))) for k in old}
        val0 = self.validate()
        info = {
            "checkpoint": str(path),
            "source_epochs": int(ck["epoch"]),
            "source_train_seconds": round(float(ck["train_seconds"]), 1),
            "source_best_val_l1": float(ck["best_val"]),
            "source_data": ck.get("data", {}),
            "val_l1_at_init": val0,
            "stats_max_abs_change": shift,
        }
        self.data_description["init_from"] = info
        _log(
            f"initialised from {path} (epoch {info['source_epochs']}); standardisation recomputed from this "
            f"training split (max |change| {shift}); val L1 at init {val0}"
        )
        return info


#: The ``b2h-robot train`` option that sets each field of a generator config (messages suggest it).
_GENERATOR_OPTIONS = {"size": "--size", "upsample": "--upsample", "dropout": "--dropout"}


def _checkpoint_generator(ck: dict[str, Any]) -> GeneratorConfig:
    return GeneratorConfig.from_dict(ck["config"]["generator"])  # an old config gets the defaults it was trained with


def generator_difference(ck: dict[str, Any], cfg: TrainConfig, ignore: tuple[str, ...] = ()) -> tuple[str, str]:
    """How checkpoint ``ck``'s network differs from the one ``cfg`` builds: ``(differences, hint)`` -- e.g.
    ``("size 64 (this run 16)", "pass --size 64")`` -- both empty when they match (``ignore``: fields left out)."""
    theirs, ours = _checkpoint_generator(ck).to_dict(), cfg.generator.to_dict()
    their_arm = ck["config"].get("arm_input", arm_input_mod.LEGACY)
    diffs, hint = [], []
    for k in theirs:
        if k in ignore or theirs[k] == ours.get(k):
            continue
        if k == "in_dim" and their_arm != cfg.arm_input:
            diffs.append(f"arm input {their_arm!r} (this run {cfg.arm_input!r})")
            hint.append(f"--arm-input {their_arm}")
            continue
        diffs.append(f"{k} {theirs[k]!r} (this run {ours.get(k)!r})")
        if k in _GENERATOR_OPTIONS:
            v = theirs[k]
            hint.append(f"{_GENERATOR_OPTIONS[k]} {v:g}" if isinstance(v, float) else f"{_GENERATOR_OPTIONS[k]} {v}")
    return ", ".join(diffs), ("pass " + " ".join(hint) if hint else "")


def check_resumable(ck: dict[str, Any], cfg: TrainConfig, path: str | Path) -> None:
    """A ValueError naming what keeps run config ``cfg`` from resuming checkpoint ``ck`` (read from ``path``)."""
    diffs, hint = generator_difference(ck, cfg)
    if diffs:
        raise ValueError(f"--resume {path}: generator config differs from this run's: {diffs}; "
                         f"{hint or 'resume with the options of the run that wrote it'}")
    if cfg.ema_decay > 0 and "generator_ema" not in ck:
        raise ValueError(f"--resume {path}: no weight average (generator_ema) to resume; it was trained without "
                         "--ema-decay, so resume it without it")


def check_init_compatible(ck: dict[str, Any], cfg: TrainConfig, path: str | Path) -> None:
    """A ValueError naming what keeps run config ``cfg`` from starting from checkpoint ``ck``'s weights (``--init``;
    dropout has no weights: a fine-tuning run may train with another rate, everything else must match)."""
    diffs, hint = generator_difference(ck, cfg, ignore=("dropout",))
    if diffs:
        raise ValueError(f"--init {path}: generator config differs from this run's: {diffs}; "
                         f"{hint + ' ' if hint else ''}(only --dropout may differ)")


def check_teacher(tcfg: TrainConfig, path: str | Path, arm_input: str, in_dim: int, fps: float) -> None:
    """A ValueError when teacher config ``tcfg`` (checkpoint ``path``) cannot teach a run reading ``arm_input``,
    ``in_dim`` input channels at ``fps`` frames per second."""
    if tcfg.arm_input != arm_input:
        raise ValueError(f"--teacher {path}: it reads arm input {tcfg.arm_input!r}, this run {arm_input!r}")
    if in_dim != tcfg.generator.in_dim:
        raise ValueError(f"--teacher {path}: it takes {tcfg.generator.in_dim} input channels, the data has {in_dim}")
    if abs(tcfg.fps - fps) > 1e-6:
        raise ValueError(f"--teacher {path}: it was trained at {tcfg.fps:g} fps, this run at --fps {fps:g}; its "
                         "outputs are motion at its own rate, so give a teacher trained at this rate or train at "
                         f"--fps {tcfg.fps:g}")


def mirrored(nc: NamedClip) -> NamedClip:
    """The left-right mirror image of a training clip (same speaker group; for augmentation)."""
    c = nc.clip
    hands = None if c.hands is None else mirror_hands(c.hands)
    clip = Clip(fps=c.fps, arms=mirror_arms(c.arms), hands=hands, meta=dict(c.meta, mirrored=True), extra=dict(c.extra))
    return NamedClip(name=nc.name + "#mirrored", group=nc.group, clip=clip)


def played_at(nc: NamedClip, factor: float, fps: float) -> NamedClip:
    """A training clip played ``factor`` times faster (below 1: slower), arms and hands alike, at ``fps`` again (for
    augmentation: the same motion at another tempo; same speaker group)."""
    c = nc.clip
    faster = Clip(fps=c.fps * factor, arms=c.arms, hands=c.hands, meta=dict(c.meta, tempo=factor), extra={})
    return NamedClip(name=f"{nc.name}#tempo{factor:g}", group=nc.group, clip=resample_clip(faster, fps))


def motion_gap(out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """L1 between the per-channel mean absolute frame-to-frame change of ``out`` and of ``target`` (both
    ``(B, C, T)``, the mean over the batch and time): how much less (or more) the output moves, not where."""
    def moved(x: torch.Tensor) -> torch.Tensor:
        return temporal_deltas(x).abs().mean(dim=(0, 2))

    return nn.functional.l1_loss(moved(out), moved(target))


class TeacherEnsemble(torch.nn.Module):
    """One or more teacher networks as one: raw network input ``(N, T, in_dim)`` in, the members' mean raw 6D
    hands ``(N, T, out_dim)`` out."""

    def __init__(self, members: list[StandardisedGenerator]) -> None:
        super().__init__()
        if not members:
            raise ValueError("a teacher ensemble needs at least one teacher")
        dims = {m.generator.config.out_dim for m in members}
        if len(dims) != 1:
            raise ValueError(f"--teacher: the teachers output different numbers of channels ({sorted(dims)})")
        self.members = torch.nn.ModuleList(members)
        self.out_dim = dims.pop()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.stack([m(x) for m in self.members]).mean(dim=0)  # one member: its output (a mean of one)


def load_teachers(paths: tuple[str, ...] | list[str], arm_input: str, in_dim: int, fps: float) -> TeacherEnsemble:
    """The teacher checkpoints' networks (eval mode: no dropout, BatchNorm with its running statistics) as one
    ensemble, each checked (:func:`check_teacher`) to read the same arm input representation (``arm_input``),
    ``in_dim`` input channels and frame rate (``fps``) as this run."""
    members = []
    for path in paths:
        ck = load_checkpoint(path)
        check_teacher(TrainConfig.from_dict(ck["config"]), path, arm_input, in_dim, fps)
        members.append(model_from_checkpoint(ck)[0])
    return TeacherEnsemble(members).eval()


def teacher_stream_outputs(teacher: TeacherEnsemble, seg: np.ndarray, window: int, read: int,
                           chunk: int = 512) -> np.ndarray:  # fmt: skip
    """What the teacher's stream shows on raw input segments ``seg (N, W + K - 1, C)``: for each of the K windows
    of ``window`` frames one frame apart, its output frame ``read``; ``(N, K, out_dim)`` raw 6D."""
    n, length, c = seg.shape
    k = length - window + 1
    out = np.empty((n, k, teacher.out_dim), dtype=np.float32)
    for i in progress(range(0, n, chunk), desc="teacher stream"):
        part = seg[i : i + chunk]
        wins = np.lib.stride_tricks.sliding_window_view(part, window, axis=1)  # (m, K, C, W)
        wins = np.ascontiguousarray(wins.transpose(0, 1, 3, 2).reshape(-1, window, c))
        with torch.inference_mode():
            y = teacher(torch.from_numpy(wins.astype(np.float32)))[:, read]
        out[i : i + chunk] = y.numpy().reshape(len(part), k, -1)
    return out


def teacher_outputs(teacher: TeacherEnsemble, x: np.ndarray, batch: int = 256) -> np.ndarray:
    """The teacher's raw 6D hands ``(N, T, out_dim)`` on raw network inputs ``x (N, T, in_dim)``, ``batch``
    windows at a time."""
    out = np.empty(x.shape[:2] + (teacher.out_dim,), dtype=np.float32)
    with torch.inference_mode():
        for i in progress(range(0, len(x), batch), desc="teacher targets"):
            out[i : i + batch] = teacher(torch.from_numpy(np.ascontiguousarray(x[i : i + batch], dtype=np.float32)))
    return out


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a training checkpoint written by :class:`Trainer` (``weights_only`` loading)."""
    path = Path(path)
    ck = load_weights_only(path)  # weights-only; a file that is not a checkpoint: one line naming it
    if not isinstance(ck, dict) or ck.get("format") != CHECKPOINT_FORMAT:
        fmt = ck.get("format") if isinstance(ck, dict) else None
        raise ValueError(
            f"{path}: not a b2h-robot training checkpoint (format {fmt!r}); "
            "official Body2Hands checkpoints go through `b2h-robot import-official`"
        )
    return ck


def exported_weights(ck: dict[str, Any]) -> dict[str, Any]:
    """The generator weights a checkpoint stands for (export, teacher, ``--init``): the weight average when it was
    trained with ``--ema-decay``, else the weights the optimiser moved."""
    return ck["generator_ema"] if "generator_ema" in ck else ck["generator"]


def model_from_checkpoint(ck: dict[str, Any]) -> tuple[StandardisedGenerator, TrainConfig]:
    """The checkpoint's network (its exported weights) and config.  Building it draws nothing from torch's global
    random generator (the weights are the checkpoint's), so reading a teacher before or after a run seeds it leaves
    the run's own initial weights the same."""
    cfg = TrainConfig.from_dict(ck["config"])
    with torch.random.fork_rng(devices=[]):
        gen = Generator(cfg.generator)
    gen.load_state_dict(exported_weights(ck))
    s = ck["stats"]
    return StandardisedGenerator(gen, s["mean_x"], s["std_x"], s["mean_y"], s["std_y"]).eval(), cfg
