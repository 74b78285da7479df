"""``b2h-robot show``: draw a few frames of a clip (or any motion file) as a stick figure."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

NAME = "show"
#: the most panels one picture holds (each is 192 px wide at the default dpi)
MAX_FRAMES = 24

HELP = "draw a few frames of a clip or motion file (arms and both hands, canonical FK) to a PNG"
DESCRIPTION = """\
Read CLIP (a clip .npz, or anything `b2h-robot convert` reads: .bvh, SMPL-X .npz, Body2Hands
folders), run the canonical forward kinematics and draw N frames spread over the clip: a front
view, a side view and the two hands in their own frames (finger curl). Needs matplotlib
(pip install 'b2h-robot[viz]').

Example:
  b2h-robot show take1.bvh --out take1.png --frames 6
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("clip", metavar="CLIP", help="clip .npz or another motion file")
    p.add_argument("--out", required=True, metavar="PNG", help="picture to write")
    p.add_argument("--frames", type=int, default=4, metavar="N", help="number of frames to draw (default 4)")
    p.add_argument("--start-s", type=float, default=None, help="only draw from this time (seconds)")
    p.add_argument("--end-s", type=float, default=None, help="only draw up to this time (seconds)")
    p.add_argument("--joint-map", default=None, metavar="MAP", help="joint map for BVH input (name or file)")
    p.add_argument("--dpi", type=int, default=80, help="picture resolution (default 80)")


def run(args: argparse.Namespace) -> int:
    from b2h_robot.common.paths import check_named_path
    from b2h_robot.formats.reader import read_motion
    from b2h_robot.formats.ros2_bag import truncation_warning

    # wrong values and an input that is not what it should be are a user's mistakes: a ValueError (a
    # ClipFormatError from the reader), which b2h_robot.cli.main reports in one line, exit 2
    if not 1 <= args.frames <= MAX_FRAMES:
        raise ValueError(f"--frames must be 1 to {MAX_FRAMES} (one panel each), got {args.frames}")
    if not 10 <= args.dpi <= 600:
        raise ValueError(f"--dpi must be 10 to 600, got {args.dpi}")
    for flag, v in (("--start-s", args.start_s), ("--end-s", args.end_s)):
        if v is not None and not math.isfinite(v):
            raise ValueError(f"{flag} must be a number of seconds, got {v}")
    if args.joint_map is not None and Path(args.clip).suffix.lower() != ".bvh":  # read_motion left it unused
        raise ValueError(f"--joint-map {args.joint_map}: maps BVH joints, and {args.clip} is not a .bvh file (it "
                         "holds canonical or recorded joints already); leave it out")  # fmt: skip
    check_named_path(args.out, "--out")
    if Path(args.out).suffix.lower() not in (".png", ".jpg", ".jpeg", ".svg", ".pdf"):
        raise ValueError(f"--out {args.out}: expected a picture file (.png, .jpg, .svg, .pdf)")
    from b2h_robot.common.paths import check_output_path, refuse_overwriting_inputs

    refuse_overwriting_inputs([("--out", args.out)], [("the clip", args.clip)])
    check_output_path(args.out, "--out")  # a folder of that name, a folder that cannot be written: before drawing
    clip = read_motion(args.clip, args.joint_map, partial=True)  # a cut-off recording: drawn up to the cut
    warning = truncation_warning(args.clip, clip)
    if warning:
        print(warning, file=sys.stderr)
    if clip.n_frames == 0:
        raise ValueError(f"{args.clip}: the clip holds no frames (0 frames): nothing to draw")
    start = 0 if args.start_s is None else max(0, int(round(args.start_s * clip.fps)))
    stop = clip.n_frames if args.end_s is None else min(clip.n_frames, int(round(args.end_s * clip.fps)) + 1)
    if start >= stop:
        lo = "the start" if args.start_s is None else f"{args.start_s:g}"
        hi = "the end" if args.end_s is None else f"{args.end_s:g}"
        raise ValueError(f"--start-s/--end-s: empty time range {lo}..{hi} s (the clip is {clip.duration_s:.2f} s)")
    try:
        from b2h_robot.viz.stick import draw_clip, pick_frames
    except ImportError as e:  # pragma: no cover
        print(f"b2h-robot show: {e}", file=sys.stderr)
        return 1
    frames = (pick_frames(stop - start, args.frames) + start).tolist()
    try:
        out = draw_clip(clip, args.out, frames=frames, dpi=args.dpi)
    except RuntimeError as e:
        print(f"b2h-robot show: {e}", file=sys.stderr)
        return 1
    print(f"wrote {out} ({len(frames)} frame{'s' if len(frames) != 1 else ''} of {clip.n_frames})")
    return 0
