"""``b2h-robot train``: train the generator on clips or the Body2Hands release."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from b2h_robot.train import args as train_args
from b2h_robot.train.run_checks import StartCheckpoints

NAME = "train"
HELP = "train the Body2Hands generator (needs the train extra)"
DESCRIPTION = """Train the generator on clip files, folders of them, or a dataset in its official layout.

--data ROOT may be a BEAT2 language folder, a ZeroEGGS data/ (or data/clean) folder, a GENEA 2022/2023
root (trn/ val/ tst/), an AMASS folder (subsets or one subset) or a Body2Hands video_data/ folder: the
dataset's own speakers and official split are used (held-out speakers where it has none), bad takes
are reported and skipped, and OUT/split.json records the datasets, their licences and the split
(docs/training.md has one section per dataset).

Windows of 64 frames (hop 32), split by speaker/clip (never windows of one clip on both sides),
L1 + adversarial every third epoch, Adam lr 1e-4, batch 128, standardisation from the training split.
Writes OUT/last.pt (resumable), OUT/best.pt, OUT/train_log.jsonl, and with --export an ONNX model; an OUT
that already holds a run is refused unless --resume continues it.  Options are checked before the data is
read; a loss that is not finite stops the run (exit 1), OUT/last.pt staying the last finite epoch.

example:
  b2h-robot train --data /work/data/corpus --out runs/b2h --epochs 30 --test-speakers s08 s09 \\
      --export runs/b2h/model.onnx
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    train_args.add_arguments(p)


def run(args: argparse.Namespace) -> int:
    from b2h_robot.train import require_torch

    require_torch()
    from b2h_robot.train.launch import run_training
    from b2h_robot.train.trainer import TrainingFailed

    try:  # a wrong input raises ValueError / OSError: b2h_robot.cli.main reports it, exit 2
        return run_training(args, _train)
    except TrainingFailed as e:  # a failure while running (a diverged loss, a full disk), not a wrong input: exit 1
        print(f"b2h-robot train: {e}", file=sys.stderr)
        return 1


def _train(args: argparse.Namespace, cfg: Any, start: StartCheckpoints) -> int:
    if args.distributed or args.mmap:
        from b2h_robot.train.distributed import run_cli

        return run_cli(args, cfg, start)
    from b2h_robot.train.launch import fit_and_report
    from b2h_robot.train.trainer import Trainer

    split = train_args.split_from_args(args)  # an unreadable or wrong-shaped clip, an empty split: exit 2
    trainer = Trainer(cfg, split, args.out, teacher=start.teacher)
    if args.resume:
        trainer.resume(args.out / "last.pt", start.resume)
    elif args.init is not None:
        trainer.init_from(args.init, start.init)
    del start  # the checkpoints read for the checks are not kept for the run
    n_val = 0 if trainer.val_x is None else len(trainer.val_x)
    print(f"{len(trainer.train_x)} training windows, {n_val} validation windows", file=sys.stderr)
    fit_and_report(trainer, args)
    return 0
