"""``b2h-robot eval``: the paper's metric for a model (planned, streaming; with and without its prior) and baselines."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from b2h_robot.common.paths import CreatedFolders, named_path_arg

NAME = "eval"
HELP = "score a generator against the median, nearest-neighbour and still-hand baselines (mm, Procrustes-aligned)"
DESCRIPTION = """Mean Euclidean error over the 42 hand keypoints after per-hand Procrustes alignment, in mm
(the canonical skeleton already has the paper's 30 cm shoulder width), per clip and pooled, for:

  model        full context (planned mode: overlapping windows), with the out-of-distribution prior
               when the model carries its statistics (b2h.ood); model_raw: the same without it
  stream_L<L>  streaming exactly as the node runs it, at each --lookahead L (default: the node's
               default L); stream_L<L>_raw without the prior
  median       the median hand pose of the evaluated clips (the paper's baseline)
  nn           nearest-neighbour segments of --train-data (the clips the model was trained on)
  relaxed      a still relaxed hand (anatomical resting posture, skeleton.anatomy.relaxed_hands)
  flat         a still flat hand

--json adds every model mode's ratio to every baseline (<p>_vs_<base>_ratio, below 1 = better),
per clip and pooled, the motion-realism ratios (finger speed, finger jerk, high-frequency share)
of every predictor, the OOD prior's unfamiliarity per clip (mean, share of eased frames), and a
"targets" block with the planned and streaming figures side by side.

--data (and --train-data) may be a dataset root in its official layout (BEAT2, ZeroEGGS, GENEA,
AMASS, Body2Hands; see docs/training.md): the takes of one part of the dataset's split are scored
(--part; default the test part, or the validation part when the test part is empty), bad takes are
reported and skipped.  The licence of the model's training data is printed with the scores.

examples:
  b2h-robot eval --model runs/beat2/model.onnx --data beat_english_v2.0.0 --train-data beat_english_v2.0.0
  b2h-robot eval --data /work/data/corpus/speaker_08 /work/data/corpus/speaker_09 \\
      --train-data /work/data/corpus/speaker_0{0..7} --json --plot err.png
  b2h-robot eval --model my.onnx --data clip.npz
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default=None,
                   help="ONNX generator file, or a shipped model: default, small (default: the shipped default)")
    p.add_argument("--data", nargs="+", required=True, metavar="PATH", help="clips/folders/motion files to score")
    p.add_argument("--train-data", nargs="+", default=None, metavar="PATH",
                   help="training clips for the nearest-neighbour baseline (omit to skip it)")
    p.add_argument("--nn-segment", type=int, default=32, help="nearest-neighbour sub-segment length, frames (32)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--plot", type=named_path_arg("file"), default=None, metavar="PNG",
                   help="write an error-over-time plot")
    p.add_argument("--label", default=None, help="a name for this evaluation (kept in the JSON)")
    p.add_argument("--threads", type=int, default=1,
                   help="onnxruntime intra-op threads, at most the CPU count (default 1)")
    p.add_argument("--part", choices=("train", "val", "test"), default=None,
                   help="with a dataset root: the part of its split to score (default test, else val)")
    p.add_argument("--test-speakers", nargs="*", default=[], metavar="SPEAKER",
                   help="with a dataset root: the speakers the model was trained without (as for train)")
    p.add_argument("--val-fraction", type=float, default=0.3, help="with a dataset root: as for train (0.3)")
    p.add_argument("--seed", type=int, default=0, help="with a dataset root: as for train (0)")
    p.add_argument("--lookahead", default=None, metavar="L,L,...|off",
                   help="score streaming as the node runs it at these lookaheads (frames), e.g. 0,2,4,8,16,32; "
                        "default: the node's default L; 'off' skips streaming")


def run(args: argparse.Namespace) -> int:
    made = CreatedFolders()  # the folder --plot made: removed again while empty if the evaluation fails
    with made.removed_on_failure():
        return _evaluate(args, made)


def _evaluate(args: argparse.Namespace, made: CreatedFolders) -> int:
    from b2h_robot.common.paths import unique_paths
    from b2h_robot.evaluate.baselines import MedianHandPose, NearestNeighbourSegments, StillHand
    from b2h_robot.evaluate.dataset import collect_clips, resample_clip
    from b2h_robot.evaluate.report import PlannedPredictor, evaluate, format_table, plot_errors
    from b2h_robot.formats.datasets import licence_lines
    from b2h_robot.model import HandGenerator
    from b2h_robot.model import metadata as md
    from b2h_robot.model.generator import max_threads
    from b2h_robot.model.ood import EASED_THRESHOLD
    from b2h_robot.node.stream import StreamConfig

    # a wrong value, an output that cannot be written, a model or data that is not there or not what it should be: a
    # ValueError or an OSError, which b2h_robot.cli.main reports in one line, exit 2
    if not 1 <= args.threads <= max_threads():
        raise ValueError(f"--threads must be >= 1 and at most this machine's CPU count ({max_threads()}), "
                         f"got {args.threads}")  # fmt: skip
    if args.nn_segment < 1:
        raise ValueError(f"--nn-segment must be a number of frames >= 1, got {args.nn_segment}")
    if args.plot is not None:  # refused before the evaluation, not after it
        _check_plot_format(args.plot)
        made.check_output_path(args.plot, "--plot")
    gen = HandGenerator(args.model, intra_op_threads=args.threads)
    licences = licence_lines(gen.metadata.get(md.KEY_TRAINING_DATA, {}))
    for line in licences:
        print(f"model {gen.path}: licence of its training data: {line}", file=sys.stderr)
    args.data = unique_paths(args.data, "--data")  # dataset roots do not read through collect_clips
    if args.train_data:
        args.train_data = unique_paths(args.train_data, "--train-data")
    clips, part = _dataset_clips(args, args.data, gen.fps, args.part)
    if clips is None:
        clips = collect_clips(args.data, what="--data")
        for c in clips:
            c.clip = resample_clip(c.clip, gen.fps)
    predictors = {"model": PlannedPredictor(gen)}
    if gen.ood is not None:
        predictors["model_raw"] = PlannedPredictor(gen, ood_prior=False)
    predictors |= {
        "median": MedianHandPose.from_clips(clips),
        "relaxed": StillHand.relaxed(),
        "flat": StillHand.flat(),
    }
    nn_info = None
    if args.train_data:
        train, _ = _dataset_clips(args, args.train_data, gen.fps, "train")
        if train is None:
            train = collect_clips(args.train_data, what="--train-data")
            for c in train:
                c.clip = resample_clip(c.clip, gen.fps)
        names = {c.name for c in train}
        overlap = sorted(names & {c.name for c in clips})
        if overlap:
            print(f"warning: {len(overlap)} evaluated clip(s) also in --train-data, e.g. {overlap[0]}", file=sys.stderr)
        nn = NearestNeighbourSegments(train, segment_frames=args.nn_segment)
        predictors["nn"] = nn
        nn_info = {"train_clips": len(train), "segments": nn.n_segments, "segment_frames": args.nn_segment}
    if args.lookahead is None:
        args.lookahead = str(StreamConfig().lookahead_frames)
    elif args.lookahead.strip().lower() in ("off", "none", ""):
        args.lookahead = None
    if args.lookahead:
        from b2h_robot.node.lookahead import parse_lookaheads, streaming_predictors

        predictors.update(streaming_predictors(gen, parse_lookaheads(args.lookahead)))
    report = evaluate(clips, predictors)
    report.eased_threshold = EASED_THRESHOLD
    report.streaming = f"stream_L{StreamConfig().lookahead_frames}"
    extra = {
        "model": str(gen.path),
        "data": [str(p) for p in args.data],
        "metric": "mean 42-keypoint error after per-hand similarity Procrustes, mm, 0.30 m shoulder width",
        "training_data_licence": licences,
        "ood_prior": gen.ood_status,
    }
    if part is not None:
        extra["dataset_part"] = part
    if nn_info:
        extra["nn"] = nn_info
    if args.label:
        extra["label"] = args.label
    if args.plot is not None:
        plot_errors(report, str(args.plot), gen.fps)
    if args.json:
        print(json.dumps(report.to_dict(extra)))
    else:
        print(format_table(report))
        d = report.to_dict()
        ratios = {k: v for k, v in d.items() if k.endswith("_ratio") and "_vs_" in k}
        if ratios:
            print("error ratios, pooled (model mode / baseline, below 1 = the model helps):")
            for k, v in ratios.items():
                print(f"  {k.removesuffix('_ratio').replace('_vs_', ' / ')}: {v}")
        print("realism (ratios to the ground truth, 1.0 = right; n/a: the fingers do not move; see "
              "b2h_robot.evaluate.realism):")
        for p in report.predictors:
            print(f"  {p}: finger speed {_shown(d[f'{p}_finger_speed_ratio'])}, finger jerk "
                  f"{_shown(d[f'{p}_finger_jerk_ratio'])}, high-freq {_shown(d[f'{p}_high_freq_pct'], '%')}, "
                  f"frames out of anatomical range {d[f'{p}_out_of_range_pct']}%")
        print(f"  ground truth: high-freq {_shown(d['gt_high_freq_pct'], '%')}, "
              f"frames out of anatomical range {d['gt_out_of_range_pct']}%")
        print(f"OOD prior: {gen.ood_status}")
        for c in d["clips"]:
            for p, o in c.get("ood", {}).items():
                eased = 100 * o["eased_share"]
                print(f"  {_short_name(c['name'])} {p}: mean unfamiliarity {o['mean']}, eased {eased:.1f}% of frames")
        if "nn" not in predictors:
            print("(nearest-neighbour baseline skipped: give --train-data)")
    return 0


def _dataset_clips(args: argparse.Namespace, paths: list[str], fps: float, part: str | None):
    """(clips of one part of the dataset split, the part) when ``paths`` are dataset roots, else (None, None)."""
    from b2h_robot.train.data_sources import detect_datasets, split_from_datasets

    datasets = detect_datasets(paths)
    if datasets is None:
        return None, None
    wanted = [part] if part else ["test", "val"]
    split = split_from_datasets(datasets, fps=fps, test_speakers=args.test_speakers, val_fraction=args.val_fraction,
                                seed=args.seed, parts_wanted=wanted)
    chosen = part or ("test" if split.test else "val")
    clips = getattr(split, chosen)
    if not clips:
        raise ValueError(f"{[str(p) for p in paths]}: the {chosen} part of the split holds no usable takes")
    print(f"scoring the {chosen} part of {', '.join(r['dataset'] for r in split.sources)}: {len(clips)} takes "
          f"({split.sources[0]['split']})", file=sys.stderr)
    return clips, chosen


def _shown(v: float | None, unit: str = "") -> str:
    """A realism figure for the text table: ``n/a`` where it is undefined (a hand that does not move has no
    high-frequency share and no speed ratio to speak of; the JSON keeps null)."""
    return "n/a" if v is None else f"{v}{unit}"


def _check_plot_format(path: Path) -> None:
    """``--plot`` names a file type matplotlib writes (png, pdf, svg, ...), checked before the evaluation so that a
    wrong suffix does not lose it."""
    suffix = path.suffix.lower().lstrip(".")
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError("--plot needs matplotlib: pip install 'b2h-robot[viz]'") from None
    kinds = Figure().canvas.get_supported_filetypes()
    if suffix not in kinds:
        got = f"'.{suffix}'" if suffix else "no suffix"
        raise ValueError(f"--plot {path}: {got} is not an image type it can write; use one of "
                         f"{', '.join('.' + k for k in sorted(kinds))}")


def _short_name(name: str, keep: int = 40) -> str:
    return name if len(name) <= keep else "..." + name[-(keep - 3) :]
