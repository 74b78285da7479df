"""``b2h-robot export``: a training checkpoint to the b2h-robot ONNX form."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from b2h_robot.common.paths import named_path_arg

NAME = "export"
HELP = "export a training checkpoint to ONNX (standardisation and metadata inside)"
DESCRIPTION = """Export OUT/best.pt (or any Trainer checkpoint) to ONNX for the onnxruntime runtime.

The graph takes the arm input the model was trained on, (batch, time, C): b2h.arm_input, for the
shipped models bonedirs-v1 (12 channels: the upper-arm and forearm directions; the older local6d-v1
is raw 6D arms, 36), and returns raw 6D hands (batch, time, 192); the training-set standardisation
is inside.  time is the trained window (b2h.window_frames, 64) unless --stream-window makes the axis
dynamic and records the node's streaming window (the shipped models: 32 frames).  Metadata: joint
layout version, fps, window length, input/output layout, the training data description and, with
--scores, evaluation scores (the JSON printed by `b2h-robot eval --json`).  --scores-only adds scores
to an existing ONNX file's b2h.eval instead (in place, or into --out): the evaluations already there
are kept, one of the same label replaced.

The out-of-distribution statistics of the training windows (b2h.ood, the runtime's "no harm when
unsure" prior, docs/node.md) come from the checkpoint (the trainer stores them).  For a checkpoint
or model without them, --ood-data TRAIN_CLIPS fits them from the model's training clips (never
from evaluation clips); on an .onnx file it only writes b2h.ood (in place, or into --out).

examples:
  b2h-robot export runs/b2h/best.pt --out models/b2h_default.onnx
  b2h-robot eval --model models/b2h_default.onnx --data ... --json > eval.json
  b2h-robot export --scores-only models/b2h_default.onnx --scores eval.json
  b2h-robot export model.onnx --fp16-weights --out model_fp16w.onnx
  b2h-robot export models/old.onnx --ood-data /work/data/corpus/speaker_0{0..9}
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("checkpoint", type=Path,
                   help="training checkpoint (.pt), or an ONNX model with --scores-only, --ood-data, --fp16-weights "
                        "or --stream-window")
    p.add_argument("--out", type=named_path_arg("file"), help="ONNX file to write")
    p.add_argument("--scores", type=Path, action="append", default=[], metavar="JSON",
                   help="eval JSON to embed (repeatable; each file's 'label' key or file stem names it)")
    p.add_argument("--scores-only", action="store_true",
                   help="only add the --scores to the b2h.eval metadata of an ONNX file (the evaluations "
                        "already there kept, one of the same label replaced)")
    p.add_argument("--ood-data", nargs="+", default=None, metavar="PATH",
                   help="training clips to fit the b2h.ood statistics on, when the checkpoint has none "
                        "(with an .onnx file: only write b2h.ood)")
    p.add_argument("--fp16-weights", action="store_true",
                   help="store the weights as float16 (half the file; compute stays float32)")
    p.add_argument("--stream-window", type=int, default=None, metavar="FRAMES",
                   help="make the time axis dynamic and recommend this streaming window (b2h.stream_window_frames); "
                        "choose it with benchmarks/stream_window.py; works on an .onnx file with --out too")


def check_onnx_out(path: Path, what: str = "--out") -> None:
    """Refuse, naming ``what``, an output path whose name does not end in ``.onnx`` (any case): the command writes an
    ONNX model, and a name like ``clip.npz`` or ``notes.txt`` is most likely another file given by mistake.  A folder
    is left to :func:`~b2h_robot.common.paths.check_output_path`, which names it as one."""
    if not path.is_dir() and path.suffix.lower() != ".onnx":
        raise ValueError(f"{what} {path}: not an .onnx file name (the command writes an ONNX model); "
                         "give a path ending in .onnx")


#: What every ``b2h-robot eval --json`` report holds (b2h_robot.evaluate.report.EvalReport.to_dict and cli/eval.py),
#: with the JSON type each must have: a file without one of them is not an evaluation.
EVAL_JSON_KEYS: dict[str, tuple[tuple[type, ...], str]] = {
    "model_mm": ((int, float), "a number"),
    "median_mm": ((int, float), "a number"),
    "frames": ((int,), "an integer"),
    "clips": ((list,), "a list"),
    "model": ((str,), "a string"),
    "data": ((list,), "a list"),
    "metric": ((str,), "a string"),
}
_KEPT = ("model_mm", "model_raw_mm", "median_mm", "nn_mm", "relaxed_mm", "flat_mm", "frames", "clips", "data",
         "model", "targets", "ood", "ood_prior")


def _read_eval_json(p: Path) -> dict:
    """The evaluation report in ``p``, checked to be what ``b2h-robot eval --json`` writes."""
    where = f"--scores {p}"
    expected = "expected the output of `b2h-robot eval --json`"
    try:
        d = json.loads(p.read_bytes().decode("utf-8"))
    except OSError as e:
        raise OSError(f"{where}: cannot read it ({e.strerror or e})") from None
    except UnicodeDecodeError:
        raise ValueError(f"{where}: not JSON (not UTF-8 text); {expected}") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{where}: not JSON (line {e.lineno} column {e.colno}: {e.msg}); {expected}") from None
    if not isinstance(d, dict):
        raise ValueError(f"{where}: a JSON {type(d).__name__}, not an object; {expected}")
    for key, (kinds, want) in EVAL_JSON_KEYS.items():
        if key not in d:
            raise ValueError(f"{where}: no key {key!r}; {expected}")
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, kinds):
            raise ValueError(f"{where}: key {key!r} must be {want}, got {json.dumps(v)[:80]}")
    if "label" in d and not isinstance(d["label"], str):
        raise ValueError(f"{where}: key 'label' must be a string, got {d['label']!r}")
    return d


def _load_scores(paths: list[Path]) -> dict:
    out: dict[str, dict] = {}
    source: dict[str, Path] = {}
    for p in paths:
        d = _read_eval_json(p)
        keep = {k: d[k] for k in _KEPT if k in d}
        keep |= {k: v for k, v in d.items() if k.endswith("_ratio") and "_vs_" in k}  # model vs baselines
        label = str(d.get("label", p.stem))
        if label in out:  # the second would replace the first in b2h.eval without a word
            raise ValueError(f"--scores {p}: its name {label!r} (its 'label' key or file stem) is also that of "
                             f"--scores {source[label]}; give each evaluation its own `b2h-robot eval --label`")
        out[label], source[label] = keep, p
    return out


def _is_onnx(path: Path) -> bool:
    from b2h_robot.train.export import is_onnx_model

    return is_onnx_model(path)


#: what export does with an ONNX model, for the message when one is given with none of these
ONNX_OPERATIONS = ("--scores-only --scores JSON (add evaluation scores), --ood-data TRAIN_CLIPS (fit b2h.ood), "
                   "--fp16-weights or --stream-window FRAMES with --out (write a copy)")


def _check_out(args: argparse.Namespace) -> None:
    """``--out``, before anything is read: an .onnx file name that is none of the files the command reads (the
    checkpoint or model, a --scores JSON, an --ood-data clip).  The model itself only where the command updates
    its metadata (``--scores-only``; ``--ood-data`` on an .onnx file), which is done in place when --out is not
    given: naming the model there is the same update."""
    from b2h_robot.common.paths import refuse_overwriting_inputs

    if args.out is None:
        return
    onnx_in = _is_onnx(args.checkpoint)
    in_place = args.scores_only or (bool(args.ood_data) and onnx_in)
    inputs: list[tuple[str, str | Path]] = []
    if not in_place:
        inputs.append(("the model" if onnx_in else "the checkpoint", args.checkpoint))
    inputs += [("--scores", p) for p in args.scores]
    inputs += [("--ood-data", p) for p in args.ood_data or ()]  # the paths as given; the clips a folder holds are
    refuse_overwriting_inputs([("--out", args.out)], inputs)  # motion files (.npz, .bvh, .npy), never an .onnx
    check_onnx_out(args.out)


def _check_model(path: Path) -> None:
    """The ONNX file an operation updates or copies: a b2h-robot generator that opens, checked before anything is
    written (the one-line errors of :class:`~b2h_robot.model.HandGenerator`: not a loadable ONNX model, not a
    b2h-robot generator ...).  ``path`` is taken as given (not the name of a shipped model)."""
    from b2h_robot.model import HandGenerator

    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    HandGenerator(path)


def run(args: argparse.Namespace) -> int:
    from b2h_robot.train import require_torch

    require_torch()
    from b2h_robot.train.export import (
        dynamic_time_copy,
        export_checkpoint,
        fp16_weights_copy,
        update_eval_scores,
        update_ood_stats,
    )

    _check_out(args)
    if args.scores_only:  # the options first, before any file is read
        ignored = [o for o, v in (("--fp16-weights", args.fp16_weights), ("--stream-window", args.stream_window),
                                  ("--ood-data", args.ood_data)) if v]  # fmt: skip
        if ignored:  # each would be left undone: --scores-only writes the scores and nothing else
            raise ValueError(f"--scores-only writes the scores and nothing else: {', '.join(ignored)} would be "
                             "ignored; run them as a separate export")  # fmt: skip
    scores = _load_scores(args.scores) if args.scores else None
    if args.scores_only:
        if scores is None:
            raise ValueError("--scores-only needs --scores JSON (the output of `b2h-robot eval --json`)")
        _check_model(args.checkpoint)
        path = update_eval_scores(args.checkpoint, scores, args.out)
        print(f"wrote scores {', '.join(map(repr, scores))} into {path}", file=sys.stderr)
        return 0
    if _is_onnx(args.checkpoint):
        if args.ood_data:
            _check_model(args.checkpoint)
            path = update_ood_stats(args.checkpoint, args.ood_data, args.out)
            print(f"wrote b2h.ood statistics into {path}", file=sys.stderr)
            return 0
        if args.fp16_weights or args.stream_window:
            if args.out is None:
                given = "--fp16-weights" if args.fp16_weights else "--stream-window"
                raise ValueError(f"{given} on the ONNX model {args.checkpoint} writes a copy: give --out COPY.onnx")
            _check_model(args.checkpoint)
            path = fp16_weights_copy(args.checkpoint, args.out) if args.fp16_weights else args.checkpoint
            if args.stream_window:
                path = dynamic_time_copy(path, args.out, args.stream_window)
            print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)", file=sys.stderr)
            return 0
        hint = " (--scores needs --scores-only on a model)" if args.scores else ""
        raise ValueError(f"{args.checkpoint}: an ONNX model, not a training checkpoint{hint}; on a model export "
                         f"takes {ONNX_OPERATIONS}")
    if args.out is None:
        raise ValueError(f"--out is required to export {args.checkpoint}")
    path = export_checkpoint(args.checkpoint, args.out, eval_scores=scores)
    from b2h_robot.model import HandGenerator

    if HandGenerator(path).ood is None:
        if args.ood_data:
            update_ood_stats(path, args.ood_data)
        else:
            print(f"note: {args.checkpoint} has no OOD statistics and no --ood-data was given: "
                  "the prior is off for this model", file=sys.stderr)
    if args.fp16_weights:
        path = fp16_weights_copy(path, path)
    if args.stream_window:
        path = dynamic_time_copy(path, path, args.stream_window)
    print(f"exported {path} ({path.stat().st_size / 1e6:.2f} MB)", file=sys.stderr)
    return 0
