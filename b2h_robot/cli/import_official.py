"""``b2h-robot import-official``: the public Body2Hands checkpoint to our ONNX form."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from b2h_robot.common.paths import named_path_arg

NAME = "import-official"
HELP = "convert the official Body2Hands checkpoint (.pth + preprocess .npz) to ONNX"
DESCRIPTION = """Convert ours_wb_arm2wh_checkpoint.pth and its ours_wb_arm2wh_preprocess_core.npz
(body_mean_X, body_std_X, body_mean_Y, body_std_Y) to an ONNX generator that takes canonical arms
and returns canonical 2 x 16 hand joints (Adam's 42 joints mapped by b2h_robot.formats.body2hands).
The .pth is read with torch.load(..., weights_only=True).  Needs the train extra.
A checkpoint with a NaN or inf weight is refused (naming the tensor) and nothing is written.

The model records its training data as the Body2Hands release (CC BY-NC 4.0: non-commercial use
only); `b2h-robot info --model OUT` and `eval` print that licence, and the import prints the notice.

Note: the released checkpoint was not available to this project; the converter is tested on a
checkpoint with exactly the official key layout and shapes.

example:
  b2h-robot import-official ours_wb_arm2wh_checkpoint.pth \\
      --preprocess ours_wb_arm2wh_preprocess_core.npz --out b2h_official.onnx
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("checkpoint", type=Path, help="the official .pth checkpoint")
    p.add_argument("--preprocess", type=Path, required=True, help="the *_preprocess_core.npz statistics")
    p.add_argument("--out", type=named_path_arg("file"), required=True, help="ONNX file to write")
    p.add_argument("--fps", type=float, default=30.0,
                   help="frame rate the model was trained at, 1 to 1000 (default 30, the Body2Hands release's)")


def run(args: argparse.Namespace) -> int:
    from b2h_robot.cli.export import check_onnx_out
    from b2h_robot.common.paths import output_file, refuse_overwriting_inputs
    from b2h_robot.train import require_torch

    require_torch()
    from b2h_robot.formats.clip import check_fps
    from b2h_robot.train.official import write_official_onnx

    fps = check_fps(args.fps, "--fps", "value")  # the options first, before the checkpoint is read (once)
    refuse_overwriting_inputs([("--out", args.out)], [("the checkpoint", args.checkpoint),
                                                      ("--preprocess", args.preprocess)])
    check_onnx_out(args.out)
    with output_file(args.out, "--out") as out:  # its folder made if need be: removed again if the import fails
        path = write_official_onnx(args.checkpoint, args.preprocess, out, fps=fps)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)", file=sys.stderr)
    return 0
