"""``b2h-robot train``: train the generator on clips or the Body2Hands release."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from b2h_robot.common.paths import unique_paths
from b2h_robot.train import args as train_args
from b2h_robot.train.run_checks import (
    CreatedFolders,
    StartCheckpoints,
    check_checkpoints,
    check_options,
    prepare_outputs,
)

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
    from b2h_robot.train.trainer import TrainingDiverged

    check_options(args)  # every option before any data is read: a wrong value costs seconds, not a training run
    args.data = unique_paths(args.data, "--data")
    made = CreatedFolders()
    ok = False
    try:
        prepare_outputs(args, made)
        cfg = train_args.config_from_args(args)
        rc = _train(args, cfg, check_checkpoints(args, cfg))
        ok = rc == 0
        return rc
    except TrainingDiverged as e:  # a failure while running, not a wrong input: exit 1
        print(f"b2h-robot train: {e}", file=sys.stderr)
        return 1
    finally:
        if not ok:
            made.remove_if_empty()  # a failed run leaves no empty folder it made (its checkpoints stay)


def _train(args: argparse.Namespace, cfg: Any, start: StartCheckpoints) -> int:
    if args.distributed or args.mmap:
        from b2h_robot.train.distributed import run_cli

        return run_cli(args, start)
    from b2h_robot.train.trainer import Trainer

    try:
        split = train_args.split_from_args(args)
    except (FileNotFoundError, ValueError) as e:  # an unreadable or wrong-shaped clip, an empty split
        print(f"b2h-robot train: {e}", file=sys.stderr)
        return 2
    trainer = Trainer(cfg, split, args.out, teacher=start.teacher)
    if args.resume:
        trainer.resume(args.out / "last.pt", start.resume)
    elif args.init is not None:
        trainer.init_from(args.init, start.init)
    del start  # the checkpoints read for the checks are not kept for the run
    n_val = 0 if trainer.val_x is None else len(trainer.val_x)
    print(f"{len(trainer.train_x)} training windows, {n_val} validation windows", file=sys.stderr)
    try:
        summary = trainer.fit()
    except OSError as e:  # a checkpoint that cannot be written (a full disk, a folder gone): a failure while running
        print(f"b2h-robot train: {e} (OUT/last.pt, if there is one, is the last epoch written)", file=sys.stderr)
        return 1
    print(json.dumps(summary))
    if summary.get("best_val_l1_note"):
        print(f"note: best_val_l1 is null: {summary['best_val_l1_note']}", file=sys.stderr)
    if args.export is not None:
        from b2h_robot.train.export import export_checkpoint

        export_checkpoint(args.out / "best.pt", args.export)
        print(f"exported {args.export}", file=sys.stderr)
    return 0
