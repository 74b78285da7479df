"""The ``b2h-robot train`` command line: its arguments and what they mean for training.

Used by :mod:`b2h_robot.cli.train` and by ``python -m b2h_robot.train.distributed`` (under ``torchrun``),
so both read the same options.  Imports nothing heavy: torch is imported by the functions that need it.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from b2h_robot.common.paths import named_path_arg

__all__ = ["add_arguments", "argument_conflict", "split_from_args", "config_from_args"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", nargs="+", required=True, metavar="PATH",
                   help="clip files, folders, or dataset roots (BEAT2, ZeroEGGS, GENEA, AMASS, Body2Hands)")
    p.add_argument("--out", required=True, type=named_path_arg("folder"),
                   help="output folder for checkpoints and the log")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--adv-weight", type=float, default=0.1, help="weight of the adversarial term (default 0.1)")
    p.add_argument("--adv-every", type=int, default=3, help="every Nth epoch is adversarial (0 = never)")
    p.add_argument("--dropout", type=float, default=0.5)
    p.add_argument("--size", type=int, default=256, help="embedding size P = D (default 256)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=None, help="torch threads (default 2, or 1 on a one-core machine)")
    p.add_argument("--fps", type=float, default=30.0, help="clips are resampled to this rate (default 30)")
    p.add_argument("--test-speakers", nargs="*", default=[], metavar="SPEAKER", help="speakers held out of training")
    p.add_argument("--val-speakers", nargs="*", default=[], metavar="SPEAKER",
                   help="speakers held out for validation (checkpoint selection then tracks unseen people); "
                        "default: 30%% of the other speakers' clips")
    p.add_argument("--arm-input", default=None, metavar="NAME",
                   help="network arm input representation (default bonedirs-v1, rig-invariant; local6d-v1 = the "
                        "paper's local rotations); see docs/model-card.md")
    p.add_argument("--upsample", choices=("linear", "transposed"), default="linear",
                   help="decoder/UNet upsampling: linear interpolation (default) or the paper's transposed conv")
    p.add_argument("--vel-weight", type=float, default=0.0,
                   help="weight of an L1 term on the hands' frame-to-frame deltas (default 0 = off)")
    p.add_argument("--speed-weight", type=float, default=0.0,
                   help="weight of an L1 term between how much the output and the target move (per channel, the "
                        "batch's mean absolute frame-to-frame change; default 0 = off)")
    p.add_argument("--mirror", action="store_true",
                   help="add the left-right mirror image of every training clip (doubles the training windows)")
    p.add_argument("--tempo", type=_tempo_list, default=(), metavar="F[,F...]",
                   help="add a copy of every training clip (and of its mirror) played F times faster, arms and hands "
                        "alike (e.g. 1.5 for arms quicker than the corpus's; below 1 slower; default: none)")
    p.add_argument("--input-offset", type=float, default=0.0, metavar="STD", dest="input_offset_std",
                   help="add to each input channel of a training window a random offset, constant over the window, of "
                        "this standard deviation in standardised units (another resting posture; default 0 = off)")
    p.add_argument("--recon-loss", choices=("l1", "l2"), default="l1",
                   help="reconstruction term on the hands: l1 (default, the paper's) or l2 (mean squared error: the "
                        "conditional mean); validation stays L1")
    p.add_argument("--ema-decay", type=float, default=0.0, metavar="D",
                   help="validate, select and export an exponential moving average of the generator's weights "
                        "(average = D x average + (1 - D) x weights after each update, e.g. 0.997; default 0 = off)")
    p.add_argument("--teacher", type=Path, nargs="+", default=None, metavar="CKPT",
                   help="knowledge distillation: training checkpoints whose outputs on the training windows (their "
                        "mean, when several: an ensemble) replace the ground truth as the training target "
                        "(validation stays on the ground truth)")
    p.add_argument("--teacher-window", type=int, default=0, metavar="FRAMES",
                   help="with --teacher: also distil on windows of FRAMES frames (the teacher's outputs on them), so "
                        "the student copies the teacher as the streaming node runs it (e.g. 32; default 0 = off)")
    p.add_argument("--teacher-tail", type=int, default=0, metavar="FRAMES",
                   help="with --teacher-window: the short windows' loss counts only their last FRAMES frames, the ones "
                        "the streaming node reads (lookahead + 2, e.g. 6; default 0 = the whole window)")
    p.add_argument("--teacher-stream", type=int, default=0, metavar="K",
                   help="with --teacher-window W: distil the stream itself: sequences of K windows one frame apart, "
                        "the loss on the frame of each the node emits (W - 1 - --stream-lookahead), values and "
                        "frame-to-frame changes (default 0 = off)")
    p.add_argument("--stream-lookahead", type=int, default=4, metavar="FRAMES",
                   help="with --teacher-stream: the node's lookahead (default 4, the node's default)")
    p.add_argument("--stream-delta-weight", type=float, default=5.0,
                   help="with --teacher-stream: weight of the streamed frame-to-frame changes' L1 (default 5)")
    p.add_argument("--val-fraction", type=float, default=0.3,
                   help="share of the remaining frames for validation (a dataset root without an official split: "
                        "share of its speakers held out for validation)")
    p.add_argument("--max-steps-per-epoch", type=int, default=None)
    p.add_argument("--time-budget-min", type=float, default=None, help="stop after the epoch that crosses this budget")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--init", type=Path, default=None, metavar="CKPT",
                   help="a new run starting from CKPT's generator/discriminator weights (fine-tuning); "
                        "standardisation from this run's training split, fresh optimisers")
    p.add_argument("--export", type=named_path_arg("file"), default=None, metavar="ONNX",
                   help="export OUT/best.pt to this ONNX file")
    p.add_argument("--distributed", action="store_true",
                   help="DistributedDataParallel under torchrun (gloo on CPU, NCCL on GPUs); see docs/training.md")
    p.add_argument("--backend", choices=("gloo", "nccl"), default=None, help="with --distributed (default: by device)")
    p.add_argument("--mmap", action="store_true",
                   help="memory-mapped data (little RAM): the Body2Hands release as it is, other datasets converted "
                        "once into OUT/mmap_cache")


def tempo_factor_ok(v: float) -> bool:
    """Whether ``v`` is a usable ``--tempo`` factor (also :class:`~b2h_robot.train.trainer.TrainConfig`'s check):
    finite, from 0.25 to 4, and not 1 (1 is the clip itself)."""
    return math.isfinite(v) and 0.25 <= v <= 4.0 and v != 1.0


def _tempo_list(s: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in s.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a comma list of factors such as 1.5 or 0.8,1.5, got {s!r}") \
            from None
    if not out or not all(tempo_factor_ok(v) for v in out):
        raise argparse.ArgumentTypeError(f"expected factors from 0.25 to 4 other than 1, got {s!r}")
    return out


def argument_conflict(args: argparse.Namespace) -> str | None:
    """The message for options that exclude each other, or None when they can run together."""
    if args.resume and args.init is not None:
        return "--resume and --init exclude each other (--resume continues OUT/last.pt)"
    if args.mmap and (getattr(args, "mirror", False) or getattr(args, "tempo", ())):
        return "--mirror and --tempo need the in-memory loader: --mmap reads the cached windows as they are"
    if args.init is not None and (args.distributed or args.mmap):
        return "--init is only supported by the single-process trainer (not --distributed/--mmap)"
    if getattr(args, "ema_decay", 0.0) and (args.distributed or args.mmap):
        return "--ema-decay is only supported by the single-process trainer (not --distributed/--mmap)"
    if getattr(args, "teacher", None) is not None and (args.distributed or args.mmap):
        return "--teacher is only supported by the single-process trainer (not --distributed/--mmap)"
    if getattr(args, "teacher_window", 0) and getattr(args, "teacher", None) is None:
        return f"--teacher-window {args.teacher_window} needs --teacher (it distils the teacher on short windows)"
    return None


def split_from_args(args: argparse.Namespace):
    """Read ``--data`` and split it (``--test-speakers``, ``--val-fraction``, ``--seed``)."""
    from b2h_robot.evaluate.dataset import collect_clips, resample_clip, split_clips
    from b2h_robot.train.data_sources import dataset_split_from_args

    split = dataset_split_from_args(args)  # BEAT2, ZeroEGGS, GENEA, AMASS, Body2Hands roots
    if split is not None:
        return split
    clips = collect_clips(args.data, what="--data")
    for c in clips:
        c.clip = resample_clip(c.clip, args.fps)
    split = split_clips(clips, val_fraction=args.val_fraction, test_groups=args.test_speakers,
                        val_groups=getattr(args, "val_speakers", None) or (), seed=args.seed)
    print(
        f"data: {len(clips)} clips; train {len(split.train)} clips ({split.groups('train')}), "
        f"val {len(split.val)}, held out {len(split.test)} ({split.groups('test')})",
        file=sys.stderr,
    )
    return split


def config_from_args(args: argparse.Namespace):
    """The :class:`~b2h_robot.train.trainer.TrainConfig` of the command line."""
    from b2h_robot.skeleton import arm_input
    from b2h_robot.train.nets import GeneratorConfig
    from b2h_robot.train.trainer import TrainConfig

    rep = arm_input.check(getattr(args, "arm_input", None) or arm_input.DEFAULT)
    return TrainConfig(
        arm_input=rep,
        vel_weight=getattr(args, "vel_weight", 0.0),
        speed_weight=getattr(args, "speed_weight", 0.0),
        mirror=bool(getattr(args, "mirror", False)),
        tempo=tuple(getattr(args, "tempo", ()) or ()),
        input_offset_std=float(getattr(args, "input_offset_std", 0.0)),
        recon_loss=str(getattr(args, "recon_loss", "l1")),
        ema_decay=float(getattr(args, "ema_decay", 0.0)),
        teacher=tuple(str(t) for t in getattr(args, "teacher", None) or ()),
        teacher_window=int(getattr(args, "teacher_window", 0) or 0),
        teacher_tail=int(getattr(args, "teacher_tail", 0) or 0),
        teacher_stream=int(getattr(args, "teacher_stream", 0) or 0),
        stream_lookahead=int(getattr(args, "stream_lookahead", 4)),
        stream_delta_weight=float(getattr(args, "stream_delta_weight", 5.0)),
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        adv_weight=args.adv_weight,
        adv_every=args.adv_every,
        seed=args.seed,
        threads=2 if args.threads is None else args.threads,  # (run_checks resolves the default per machine)
        fps=args.fps,
        max_steps_per_epoch=args.max_steps_per_epoch,
        time_budget_s=None if args.time_budget_min is None else args.time_budget_min * 60.0,
        generator=GeneratorConfig(size=args.size, dropout=args.dropout, in_dim=arm_input.input_dim(rep),
                                  upsample=getattr(args, "upsample", "linear")),
    )
