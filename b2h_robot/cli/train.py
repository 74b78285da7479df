"""``b2h-robot train``: train the generator on clips or the Body2Hands release."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from b2h_robot.train import args as train_args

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
Writes OUT/last.pt (resumable), OUT/best.pt, OUT/train_log.jsonl, and with --export an ONNX model.

example:
  b2h-robot train --data /work/data/corpus --out runs/b2h --epochs 30 --test-speakers s08 s09 \\
      --export runs/b2h/model.onnx
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    train_args.add_arguments(p)


def run(args: argparse.Namespace) -> int:
    from b2h_robot.train import require_torch

    require_torch()
    conflict = train_args.argument_conflict(args)
    if conflict:
        print(conflict, file=sys.stderr)
        return 2
    for flag, paths in (("--data", args.data), ("--teacher", args.teacher or []), ("--init", [args.init])):
        missing = [str(p) for p in paths if p is not None and not Path(p).exists()]
        if missing:
            print(f"b2h-robot train: {flag}: no such file or folder: {', '.join(missing)}", file=sys.stderr)
            return 2
    if args.distributed or args.mmap:
        from b2h_robot.train.distributed import run_cli

        return run_cli(args)
    from b2h_robot.train.trainer import Trainer

    try:
        split = train_args.split_from_args(args)
    except (FileNotFoundError, ValueError) as e:  # an unreadable or wrong-shaped clip, an empty split
        print(f"b2h-robot train: {e}", file=sys.stderr)
        return 2
    trainer = Trainer(train_args.config_from_args(args), split, args.out)
    if args.resume:
        last = args.out / "last.pt"
        if not last.is_file():
            print(f"--resume: {last} does not exist", file=sys.stderr)
            return 2
        trainer.resume(last)
    elif args.init is not None:
        trainer.init_from(args.init)
    n_val = 0 if trainer.val_x is None else len(trainer.val_x)
    print(f"{len(trainer.train_x)} training windows, {n_val} validation windows", file=sys.stderr)
    summary = trainer.fit()
    print(json.dumps(summary))
    if args.export is not None:
        from b2h_robot.train.export import export_checkpoint

        export_checkpoint(args.out / "best.pt", args.export)
        print(f"exported {args.export}", file=sys.stderr)
    return 0
