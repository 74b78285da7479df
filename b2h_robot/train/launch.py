"""One training run's flow, shared by ``b2h-robot train`` and the distributed entry under torchrun.

:func:`run_training` makes the checks of :mod:`b2h_robot.train.run_checks` in their order (every option before any
data is read, ``--data`` given twice read once, the run folder prepared, the configuration built once, the start
checkpoints read once) and hands them to a ``launch`` function (the single-process trainer of
:mod:`b2h_robot.cli.train`, or :func:`b2h_robot.train.distributed.run_cli`); a run that fails leaves no empty folder
it made.  :func:`fit_and_report` trains and prints the summary, the same in both.

What a caller gets back: a wrong input raises ``ValueError`` or ``OSError`` (exit 2: the user's to fix), a failure
while running raises :class:`~b2h_robot.train.trainer.TrainingFailed` (exit 1: a loss that diverged, a checkpoint
that cannot be written), so that both entry points give one exit status for one cause.  SIGTERM (``kill``,
``timeout``, a job scheduler) interrupts a run as Ctrl-C does (:func:`sigterm_interrupts`): a ``KeyboardInterrupt``,
exit 130.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from b2h_robot.common.paths import CreatedFolders, unique_paths
from b2h_robot.train import args as train_args
from b2h_robot.train.run_checks import StartCheckpoints, check_checkpoints, check_options, prepare_outputs

Launch = Callable[[argparse.Namespace, Any, StartCheckpoints], int]


def run_training(args: argparse.Namespace, launch: Launch) -> int:
    """Check, prepare and run one training run with ``launch(args, cfg, start)``; its exit status."""
    check_options(args)  # every option before any data is read: a wrong value costs seconds, not a training run
    args.data = unique_paths(args.data, "--data")
    made = CreatedFolders()
    ok = False
    try:
        with sigterm_interrupts():  # the caller reports the KeyboardInterrupt: "interrupted", exit 130
            prepare_outputs(args, made)
            cfg = train_args.config_from_args(args)
            rc = launch(args, cfg, check_checkpoints(args, cfg))
        ok = rc == 0
        return rc
    finally:
        if not ok:
            made.remove_if_empty()  # a failed run leaves no empty folder it made (its checkpoints stay)


@contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """While the body runs, SIGTERM (``kill``, ``timeout``, a scheduler ending a job) stops it as Ctrl-C does: a
    KeyboardInterrupt, so that a checkpoint being written removes its ``.tmp`` (``Trainer.save``), ``OUT/last.pt``
    stays the last whole epoch and the command exits 130.  The handler before is put back afterwards (also outside the
    main thread, where no handler can be installed, nothing is changed)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(_signum: int, _frame: object) -> None:
        raise KeyboardInterrupt

    before = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


def fit_and_report(trainer: Any, args: argparse.Namespace, *, main_rank: bool = True) -> dict[str, Any]:
    """``trainer.fit()``; on the main rank the summary as one JSON line, a note for a null ``best_val_l1`` and
    ``--export``.  A checkpoint that cannot be written is a :class:`TrainingFailed` naming what is kept."""
    from b2h_robot.train.trainer import TrainingFailed

    try:
        summary = trainer.fit()
    except OSError as e:  # a full disk, a folder gone: a failure while running, not the user's input
        raise TrainingFailed(f"{e} (OUT/last.pt, if there is one, is the last epoch written)") from e
    if not main_rank:
        return summary
    print(json.dumps(summary))
    if summary.get("best_val_l1_note"):
        print(f"note: best_val_l1 is null: {summary['best_val_l1_note']}", file=sys.stderr)
    if args.export is not None:
        from b2h_robot.train.export import export_checkpoint

        export_checkpoint(Path(args.out) / "best.pt", args.export)
        print(f"exported {args.export}", file=sys.stderr)
    return summary
