"""``b2h-robot synth``: generate the procedural conversational-gesture corpus."""

from __future__ import annotations

import argparse
import sys
import time

from b2h_robot.common.paths import check_named_path, output_folder
from b2h_robot.common.signals import signals_interrupt

NAME = "synth"
HELP = "generate the procedural gesture corpus (arms + hands, 30 fps clips) that trains the shipped model"
DESCRIPTION = """\
Generate conversational gesture for N synthetic speakers, M minutes each, deterministic under
--seed: rest, preparation, stroke, hold and retraction phases; beats, pointing, iconic, metaphoric
("presenting" with open palms) and adaptor (clasped hands) gestures; per-speaker tempo (changing
from unit to unit), amplitude, handedness, rest poses (arms hanging, hands clasped, on the belly,
a hand on the hip, arms crossed) and habitual hand shapes; postural sway, fidgets and a collar that
shares the raising of the arm. Output: DIR/speaker_XX/clip_YYY.npz (clip format, 30-60 s each, arms
and hands, per-frame phase / gesture-kind labels) and DIR/corpus.json (styles, clip list, phase and
gesture statistics, generation time). No real data is involved unless --idle-arms names a folder of
recorded idle-standing arm motion to splice into rests.

DIR must be a new or empty folder or a previous synth corpus, which is replaced (its corpus.json and
speaker_XX folders are removed first, also those of a run that was stopped); a folder holding any other
file is refused before anything is generated.

examples:
  b2h-robot synth --speakers 8 --minutes 20 --seed 0 --out corpus/
  b2h-robot synth --speakers 12 --minutes 30 --seed 0 --out corpus/ --idle-arms ../shared/data/arms/reactidle
"""


def _positive_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {s}")
    return v


def _seed(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {s!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {s}")
    return v


def _positive_float(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {s!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {s}")
    return v


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--speakers", type=_positive_int, default=8,
                   help="number of speakers, 1 to 1000 (default 8)")
    p.add_argument("--minutes", type=_positive_float, default=20.0,
                   help="minutes per speaker (default 20); at most 100000 minutes (1667 h) in the whole corpus, "
                   "speakers x minutes")
    p.add_argument("--seed", type=_seed, default=0, help="random seed; the same seed gives the same corpus (default 0)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--idle-arms",
        metavar="DIR",
        help="optional: a folder of recorded idle-standing arm motion (BVH files such as ReActIdle's, or canonical "
        "clips .npz / recordings .mcap) whose arm motion is spliced into some rests (hands stay procedural); "
        "the default corpus reads no external data",
    )
    p.add_argument(
        "--shape-strength", type=_strength_range, default=None, metavar="LO,HI",
        help="range of the speakers' gesture shape strength, how far gesture hand shapes leave the relaxed "
        "hand (default 0.35,0.65); e.g. 0,0.7 randomises it down to speakers whose hands hardly move",
    )
    p.add_argument(
        "--lax-share", type=_share, default=None, metavar="P",
        help="chance (0-1) that a gesture made at the speaker's shape strength takes the lax flat hand, a central "
        "recurrent hand shape of co-speech gesture, instead of its own shape (default 0: the library's shapes)",
    )
    p.add_argument(
        "--idle-share", type=_share, default=None, metavar="P",
        help="with --idle-arms: fraction (0-1) of rests (of at least 1.5 s) that get recorded arms (default 0.5)",
    )


def _strength_range(s: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in s.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI (two numbers), got {s!r}") from None
    if not 0.0 <= lo <= hi <= 1.0:
        raise argparse.ArgumentTypeError(f"expected 0 <= LO <= HI <= 1, got {s!r}")
    return lo, hi


def _share(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {s!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {s!r}")
    return v




def run(args: argparse.Namespace) -> int:
    from b2h_robot.synth import write_corpus
    from b2h_robot.synth.corpus import check_corpus_size, corpus_folder_problem, remove_previous_corpus

    # all inputs are checked before the output folder is made: the length per speaker (at least one clip), the
    # number of speakers and the whole corpus's minutes (a corpus of 10^8 speakers or 1e308 minutes never ends)
    started = time.monotonic()
    check_corpus_size(args.speakers, args.minutes, "--speakers", "--minutes")
    if args.idle_share is not None and not args.idle_arms:
        raise ValueError(f"--idle-share {args.idle_share:g}: only with --idle-arms (the recorded idle motion it shares "
                         "out); give --idle-arms FOLDER or leave --idle-share out")  # fmt: skip
    check_named_path(args.out, "--out", "folder")  # "" would write the corpus into the current folder
    problem = corpus_folder_problem(args.out, "--out")  # a folder holding other files: refused before any work
    if problem is not None:
        raise ValueError(problem)
    pool = None
    if args.idle_arms:
        from b2h_robot.synth.idle import load_idle_pool

        try:
            pool = load_idle_pool(args.idle_arms, share=0.5 if args.idle_share is None else args.idle_share)
        except ValueError as e:  # a ClipFormatError too: b2h_robot.cli.main reports it, naming the option, exit 2
            raise ValueError(f"--idle-arms: {e}") from e
    extra = {} if args.shape_strength is None else {"shape_strength": args.shape_strength}
    if args.lax_share is not None:
        extra["lax_share"] = args.lax_share
    with output_folder(args.out, "--out") as out, signals_interrupt():  # SIGTERM: Ctrl-C's clean-up
        if remove_previous_corpus(out):  # a previous corpus's clips go first: none of them stays beside the new one
            print(f"synth: {out}: the previous corpus there is replaced", file=sys.stderr)
        summary = write_corpus(
            out, args.speakers, args.minutes, args.seed, show_progress=not args.quiet, idle_pool=pool, **extra
        )
    print(
        f"wrote {summary['n_clips']} clips, {summary['total_hours']:.2f} h "
        f"({summary['n_speakers']} speakers x {summary['minutes_per_speaker']:g} min) to {args.out} "
        f"in {time.monotonic() - started:.1f} s",  # the whole command's time, the idle arms' loading included
        file=sys.stderr,
    )
    return 0
