"""One training run's flow, shared by ``b2h-robot train`` and the distributed entry under torchrun.

:func:`run_training` makes the checks of :mod:`b2h_robot.train.run_checks` in their order (every option before any
data is read, ``--data`` given twice read once, the run folder prepared, the configuration built once, the start
checkpoints read once) and hands them to a ``launch`` function (the single-process trainer of
:mod:`b2h_robot.cli.train`, or :func:`b2h_robot.train.distributed.run_cli`); a run that fails leaves no empty folder
it made.  :func:`fit_and_report` trains and prints the summary, the same in both.

What a caller gets back: a wrong input raises ``ValueError`` or ``OSError`` (exit 2: the user's to fix), a failure
while running raises :class:`~b2h_robot.train.trainer.TrainingFailed` (exit 1: a loss that diverged, a checkpoint
that cannot be written), so that both entry points give one exit status for one cause.  SIGTERM (``kill``,
``timeout``, a job scheduler) interrupts a run as Ctrl-C does (:func:`b2h_robot.common.signals.signals_interrupt`):
a ``KeyboardInterrupt``, exit 130; before the caller's "interrupted" the run says which epoch ``OUT/last.pt``
holds and the command that continues it (:func:`interrupted_message`).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from b2h_robot.common.paths import CreatedFolders, unique_paths
from b2h_robot.common.signals import signals_interrupt
from b2h_robot.train import args as train_args
from b2h_robot.train.run_checks import StartCheckpoints, check_checkpoints, check_options, prepare_outputs

Launch = Callable[[argparse.Namespace, Any, StartCheckpoints], int]


def run_training(args: argparse.Namespace, launch: Launch) -> int:
    """Check, prepare and run one training run with ``launch(args, cfg, start)``; its exit status."""
    given = dict(vars(args))  # the options as given, for the command that continues an interrupted run
    check_options(args)  # every option before any data is read: a wrong value costs seconds, not a training run
    args.data = unique_paths(args.data, "--data")
    made = CreatedFolders()
    ok = False
    try:
        with signals_interrupt():  # SIGTERM as Ctrl-C: a checkpoint being written removes its .tmp
            try:
                prepare_outputs(args, made)
                cfg = train_args.config_from_args(args)
                rc = launch(args, cfg, check_checkpoints(args, cfg))
            except KeyboardInterrupt:
                if _main_rank(args):
                    print(interrupted_message(Path(args.out), given), file=sys.stderr, flush=True)
                raise  # the caller reports it: "interrupted", exit 130
        ok = rc == 0
        return rc
    finally:
        if not ok:
            made.remove_if_empty()  # a failed run leaves no empty folder it made (its checkpoints stay)


def _main_rank(args: argparse.Namespace) -> bool:
    """Whether this process speaks for the run: always, but under ``--distributed`` only rank 0 (torchrun's
    ``RANK``), so that an interrupted run of 8 processes says what to do once."""
    return not getattr(args, "distributed", False) or os.environ.get("RANK", "0") == "0"


def interrupted_message(out: Path, given: dict[str, Any]) -> str:
    """What an interrupted run left (the epoch ``out/last.pt`` holds, or that no checkpoint was written yet) and the
    command that continues it (``--resume``) or, without a checkpoint, starts it again."""
    last = out / "last.pt"
    if last.is_file():
        try:
            from b2h_robot.train.trainer import load_checkpoint

            kept = f"{last} holds epoch {int(load_checkpoint(last)['epoch'])}"
        except Exception as e:  # the message must still be printed: the reason is named in it
            return (f"b2h-robot train: stopped; {last} could not be read back ({' '.join(str(e).split())}); "
                    f"to continue: {resume_command(given, resume=True)}")
        return f"b2h-robot train: stopped; {kept}; to continue: {resume_command(given, resume=True)}"
    return (f"b2h-robot train: stopped before the first epoch ended: no checkpoint was written in {out}; to start "
            f"again: {resume_command(given, resume=False)}")


def resume_command(given: dict[str, Any], *, resume: bool) -> str:
    """The command line of the run whose options were ``given`` (the namespace as parsed), with ``--resume`` (and
    without ``--init``, which it excludes: the weights are in ``OUT/last.pt``) when ``resume``, else without it.
    Options at their default are left out; each value is shell-quoted."""
    parser = argparse.ArgumentParser(add_help=False)
    train_args.add_arguments(parser)
    words: list[str] = []
    for action in parser._actions:
        option = action.option_strings[-1]
        value = given.get(action.dest, action.default)
        if action.dest == "resume" or (resume and action.dest == "init"):
            continue
        if value is None or value == action.default or (isinstance(action, argparse._StoreTrueAction) and not value):
            continue
        if isinstance(action, argparse._StoreTrueAction):
            words.append(option)
        elif isinstance(value, list):
            words += [option, *(str(v) for v in value)]
        elif isinstance(value, tuple):  # --tempo 1.5,0.8
            words += [option, ",".join(f"{v:g}" for v in value)]
        else:
            words += [option, str(value)]
    if resume:
        words.append("--resume")
    if given.get("distributed"):
        world, local = os.environ.get("WORLD_SIZE"), os.environ.get("LOCAL_WORLD_SIZE")
        runner = (f"torchrun --nproc-per-node {local}" if world is not None and world == local
                  else "torchrun (the same torchrun options)")  # fmt: skip
        prog = f"{runner} -m b2h_robot train"
    else:
        prog = "b2h-robot train"
    return " ".join([prog, *(shlex.quote(w) for w in words)])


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
