"""The checks a training run makes before it reads any data, and its run folder.

Shared by ``b2h-robot train`` (:mod:`b2h_robot.cli.train`) and the distributed entry
(``python -m b2h_robot.train.distributed``, :func:`b2h_robot.train.distributed.main`), so that both refuse the same
options, the same existing run folder and the same mismatched checkpoints, naming the option as typed.
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from b2h_robot.common.paths import CreatedFolders
from b2h_robot.model.generator import max_threads
from b2h_robot.train import args as train_args

if TYPE_CHECKING:
    from b2h_robot.train.trainer import TeacherEnsemble

#: What makes a folder a run folder: a new run there would replace its checkpoints and append to its log.
RUN_FILES = ("last.pt", "best.pt", "train_log.jsonl")
SEED_MAX = 2**32 - 1


# -- the checks made before any data is read ----------------------------------------------------------------------


def _show(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _expect(ok: bool, option: str, value: Any, expected: str) -> None:
    if not ok:
        raise ValueError(f"{option} {_show(value)}: expected {expected}")


def check_options(args: argparse.Namespace) -> None:
    """A ValueError naming the option as typed and its value for the first option out of its range, of options
    that exclude each other, or of an input path that does not exist."""
    from b2h_robot.evaluate.dataset import WINDOW_FRAMES
    from b2h_robot.formats.clip import fps_problem

    conflict = train_args.argument_conflict(args)
    if conflict:
        raise ValueError(conflict)

    def g(name: str, default: Any = None) -> Any:  # an option the namespace may lack (the distributed entry's)
        return getattr(args, name, default)

    _expect(args.epochs >= 1, "--epochs", args.epochs, "an integer >= 1")
    _expect(args.batch_size >= 1, "--batch-size", args.batch_size, "an integer >= 1")
    _expect(args.adv_every >= 0, "--adv-every", args.adv_every, "an integer >= 0 (0 = no adversarial epochs)")
    if args.batch_size < 2 and 0 < args.adv_every <= args.epochs:
        raise ValueError(f"--batch-size {args.batch_size}: expected at least 2 with adversarial epochs (the "
                         "discriminator's batch normalisation needs two windows per batch), or pass --adv-every 0")
    _expect(args.size >= 1, "--size", args.size, "an integer >= 1 (the smallest network the generator builds)")
    _expect(0 <= args.seed <= SEED_MAX, "--seed", args.seed, f"an integer from 0 to {SEED_MAX}")
    cpus = max_threads()
    if args.threads is None:  # the default: two threads, one on a one-core machine
        args.threads = min(2, cpus)
    _expect(1 <= args.threads <= cpus, "--threads", args.threads, f"an integer from 1 to {cpus} (this machine's CPUs)")
    if args.max_steps_per_epoch is not None:
        _expect(args.max_steps_per_epoch >= 1, "--max-steps-per-epoch", args.max_steps_per_epoch,
                "an integer >= 1 (leave it out for no limit)")

    def finite(option: str, v: float, low: float, high: float | None = None, *, strict_low: bool = False,
               expected: str = "") -> None:  # in [low, high): the shares and rates below 1
        ok = math.isfinite(v) and (v > low if strict_low else v >= low)
        if high is not None:
            ok = ok and v < high
        if not expected:
            expected = f"a finite number {'>' if strict_low else '>='} {low:g}"
        _expect(ok, option, v, expected)

    finite("--lr", args.lr, 0.0, strict_low=True)
    finite("--adv-weight", args.adv_weight, 0.0, expected="a finite number >= 0 (0 = no adversarial term)")
    finite("--dropout", args.dropout, 0.0, 1.0, expected="a rate from 0 to below 1")
    fps_wrong = fps_problem(args.fps)
    if fps_wrong is not None:
        raise ValueError(f"--fps {fps_wrong}")
    finite("--val-fraction", args.val_fraction, 0.0, 1.0, expected="a share from 0 to below 1")
    if args.time_budget_min is not None:
        finite("--time-budget-min", args.time_budget_min, 0.0, strict_low=True,
               expected="a finite number of minutes > 0 (leave it out for no budget)")
    finite("--ema-decay", float(g("ema_decay", 0.0)), 0.0, 1.0, expected="a number from 0 (off) to below 1, e.g. 0.997")
    for option, name in (("--vel-weight", "vel_weight"), ("--speed-weight", "speed_weight"),
                         ("--input-offset", "input_offset_std"), ("--stream-delta-weight", "stream_delta_weight")):
        finite(option, float(g(name, 0.0)), 0.0, expected="a finite number >= 0 (0 = off)")

    window, tail, stream = int(g("teacher_window", 0)), int(g("teacher_tail", 0)), int(g("teacher_stream", 0))
    lookahead = int(g("stream_lookahead", 4))
    _expect(window == 0 or (8 <= window < WINDOW_FRAMES and window % 4 == 0), "--teacher-window", window,
            f"0 (off) or a multiple of 4 from 8 to {WINDOW_FRAMES - 4} (shorter than the {WINDOW_FRAMES}-frame "
            "training window)")
    _expect(tail >= 0, "--teacher-tail", tail, "an integer >= 0 (0 = the whole window)")
    if tail and not window:
        raise ValueError(f"--teacher-tail {tail} needs --teacher-window (it weights the short windows' last frames)")
    _expect(tail <= window, "--teacher-tail", tail, f"1 to --teacher-window ({window}) frames")
    _expect(stream >= 0 and stream != 1 and stream <= 64, "--teacher-stream", stream,
            "0 (off) or 2 to 64 consecutive windows")
    if stream and (not window or tail):
        raise ValueError(f"--teacher-stream {stream} needs --teacher-window (the streaming window) and no "
                         "--teacher-tail (the stream's loss is on the frame the node emits)")
    _expect(lookahead >= 0, "--stream-lookahead", lookahead, "an integer >= 0")
    if stream:
        _expect(lookahead <= window - 2, "--stream-lookahead", lookahead, f"0 to {window - 2} frames (below "
                f"--teacher-window {window} minus 1)")

    if g("backend") is not None and not args.distributed:
        raise ValueError(f"--backend {args.backend} is only used with --distributed (one process has no backend)")
    both = sorted(set(args.test_speakers or ()) & set(g("val_speakers") or ()))
    if both:
        raise ValueError(f"--test-speakers and --val-speakers both name {both}; a speaker is held out for testing or "
                         "for validation, not both")
    for flag, paths in (("--data", args.data), ("--teacher", args.teacher or []), ("--init", [args.init])):
        missing = [str(p) for p in paths if p is not None and not Path(p).exists()]
        if missing:
            raise ValueError(f"{flag}: no such file or folder: {', '.join(missing)}")
    for flag, paths in (("--teacher", args.teacher or []), ("--init", [args.init])):
        folders = [str(p) for p in paths if p is not None and Path(p).is_dir()]
        if folders:
            raise ValueError(f"{flag}: {', '.join(folders)} is a folder; expected a checkpoint file (.pt)")


def prepare_outputs(args: argparse.Namespace, made: CreatedFolders) -> None:
    """``--out`` a folder that can be written and holds no run unless ``--resume`` (then its ``last.pt``);
    ``--export`` a file that can be written (``check_output_path``)."""
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: is a file, expected a folder")
    if args.resume:
        if not (out / "last.pt").is_file():
            raise ValueError(f"--resume: {out / 'last.pt'} does not exist; nothing to resume (leave out --resume to "
                             "start a new run there)")
    else:
        held = [n for n in RUN_FILES if (out / n).exists()]
        if held:
            raise ValueError(f"--out {out} holds a run ({', '.join(held)}); pass --resume to continue it, or another "
                             "--out")
    made.mkdir(out, "--out", out)
    probe = out / f".b2h-train.{os.getpid()}.probe"
    try:
        probe.open("xb").close()
        probe.unlink()
    except OSError as e:
        raise ValueError(f"--out {out}: cannot write in it ({e.strerror or e})") from None
    if args.export is not None:
        export = Path(args.export)
        own = {(out / n).resolve(): n for n in RUN_FILES}
        if export.resolve() in own:
            raise ValueError(f"--export {export}: is the run's own {own[export.resolve()]}; give another file, e.g. "
                             f"{out / 'model.onnx'}")
        above = next((p for p in export.parents if p.exists()), None)
        if above is not None and not above.is_dir():
            raise ValueError(f"--export {export}: is inside {above}, a file; expected a file path in a folder")
        made.check_output_path(export, "--export")  # a folder, a path under a file, no write permission: refused now


@dataclass
class StartCheckpoints:
    """The checkpoints a run starts from, read and checked once by :func:`check_checkpoints` and handed to the
    trainer, which uses them instead of reading the files again."""

    resume: dict[str, Any] | None = None  # --resume: OUT/last.pt
    init: dict[str, Any] | None = None  # --init CKPT
    teacher: TeacherEnsemble | None = None  # --teacher CKPT...: their networks, one ensemble


def check_checkpoints(args: argparse.Namespace, cfg: Any) -> StartCheckpoints:
    """The checkpoints the run starts from (``--resume``'s ``last.pt``, ``--init``, ``--teacher``), read once and
    checked to fit this run's network and frame rate: now, not after the data is read."""
    from b2h_robot.train.trainer import check_init_compatible, check_resumable, load_checkpoint, load_teachers

    start = StartCheckpoints()
    if args.resume:
        last = Path(args.out) / "last.pt"
        start.resume = load_checkpoint(last)
        check_resumable(start.resume, cfg, last)
        done = int(start.resume["epoch"])
        if args.epochs <= done:  # the run would train nothing and exit 0 as if it had
            raise ValueError(f"--resume: {last} has already done {done} epoch{'s' if done != 1 else ''}; --epochs "
                             f"{args.epochs} trains nothing: give --epochs above {done}"
                             + (f" (to export it as it is: b2h-robot export {Path(args.out) / 'best.pt'} --out "
                                f"{args.export})" if args.export is not None else ""))
    elif args.init is not None:
        start.init = load_checkpoint(args.init)
        check_init_compatible(start.init, cfg, args.init)
    if args.teacher:
        start.teacher = load_teachers(args.teacher, cfg.arm_input, cfg.generator.in_dim, cfg.fps)
    return start
