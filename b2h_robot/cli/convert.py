"""``b2h-robot convert``: motion files (BVH, SMPL-X/SMPL+H .npz, Body2Hands .npy) -> canonical clips."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

NAME = "convert"
HELP = "convert BVH / SMPL-X / SMPL+H / Body2Hands motion files into canonical clip files (.npz)"
DESCRIPTION = """\
Read each input with the reader its extension and contents call for, re-express its rotations in
the canonical SMPL-X T-pose skeleton (BVH: through forward kinematics, with a joint map detected
from the joint names: zeggs, genea, smplx) and write a clip .npz.

OUT is a clip file when there is one input (a .npz path, any case; .npz is added to a name without a suffix,
and another suffix is refused), otherwise a folder (inputs keep their stem: a.bvh -> OUT/a.npz; a second
input of the same stem -> OUT/a_2.npz). An output that would replace one of the inputs (a folder converted
into itself that holds .npz clips, OUT/take.npz beside the input take.npz) is refused before anything is written.
Folders given as inputs are searched for .bvh / .npz files (a Body2Hands folder holding
full_bodies2.npy is read as one clip). Every bad file is reported with the reason (file and line or
key) and the others are still converted; the exit status is 1 if any failed. A truncated or damaged
.mcap recording is a bad file unless --partial, which converts the poses before the damage (a warning
says how many).

A single input that is a dataset root in its official layout (BEAT2, ZeroEGGS, GENEA, AMASS,
Body2Hands; docs/training.md) is converted take by take into OUT/<part>/<speaker>/<take>.npz with the
split training would use, OUT/split.json (datasets, licences, split, skipped takes with reasons);
bad takes are reported and skipped (exit status 1 only when none could be converted).

Examples:
  b2h-robot convert beat_english_v2.0.0 --out beat2_clips/
  b2h-robot convert take1.bvh --out take1.npz
  b2h-robot convert mocap/*.bvh --out clips/
  b2h-robot convert odd_skeleton.bvh --joint-map my_map.toml --out odd.npz
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("inputs", nargs="+", metavar="IN", help="motion files or folders")
    p.add_argument("--out", required=True, metavar="OUT", help="output clip file (one input) or folder")
    p.add_argument(
        "--joint-map",
        metavar="MAP",
        default=None,
        help="joint map for BVH inputs: a built-in name (zeggs, genea, smplx) or a .toml/.json file "
        "(default: detect from the joint names)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar, no per-file lines")
    p.add_argument("--fps", type=float, default=None,
                   help="dataset roots: resample every take to this rate (default: keep each take's rate)")
    p.add_argument("--partial", action="store_true",
                   help="convert a truncated or damaged .mcap recording (the node killed) up to the damage, with a "
                   "warning (default: such a file is an error)")


def _expand(inputs: list[str]) -> list[Path]:
    out: list[Path] = []
    for s in inputs:
        p = Path(s)
        if p.is_dir():
            if (p / "full_bodies2.npy").is_file():
                out.append(p)
                continue
            found = sorted(q for q in p.rglob("*") if q.suffix.lower() in (".bvh", ".npz") and q.is_file())
            if not found:
                print(f"warning: {p}: no .bvh or .npz files in this folder", file=sys.stderr)
            out.extend(found)
        else:
            out.append(p)
    return out


def _targets(files: list[Path], out: Path, single: bool) -> list[Path]:
    """The clip file each input is written to, planned before any is written: ``out`` itself for a single input
    (``.npz`` added to a name without a suffix; a ``.NPZ`` suffix kept as given), otherwise ``out/<stem>.npz``,
    ``<stem>_2``, ``<stem>_3`` ... for inputs of the same stem."""
    if single:
        return [out if out.suffix.lower() == ".npz" else out.with_name(out.name + ".npz")]
    used: set[str] = set()
    targets = []
    for f in files:
        stem = f.name if f.is_dir() else f.stem
        name = stem
        k = 1
        while name in used:
            k += 1
            name = f"{stem}_{k}"
        used.add(name)
        targets.append(out / f"{name}.npz")
    return targets


def run(args: argparse.Namespace) -> int:
    from b2h_robot.common.paths import check_named_path, refuse_overwriting_inputs
    from b2h_robot.formats.clip import ClipFormatError, fps_problem, save_clip
    from b2h_robot.formats.joint_maps import get_joint_map
    from b2h_robot.formats.reader import read_motion
    from b2h_robot.formats.ros2_bag import truncation_warning
    from b2h_robot.progress import progress

    # a wrong value, a joint map or dataset root that cannot be read (a ClipFormatError), an --out that does not fit
    # the inputs: a ValueError, which b2h_robot.cli.main reports in one line, exit 2
    check_named_path(args.out, "--out", "file or folder")  # "" would write into the current folder
    for s in args.inputs:  # "" would be read as the current folder (Path("") is ".")
        if not s.strip():
            raise ValueError(f"IN {s!r}: an empty path names no motion file or folder (it would read the current "
                             "folder); give the file or folder to convert")
    missing = [s for s in args.inputs if not os.path.lexists(s)]
    if missing:  # a wrong path is the user's input (exit 2), refused before any file is converted
        where = "" if Path(missing[0]).is_absolute() else f" (relative to {Path.cwd()})"
        raise ValueError(f"IN {missing[0]}: no such file or folder{where}"
                         + (f"; {len(missing) - 1} more missing: {missing[1:4]}" if len(missing) > 1 else ""))
    fps_wrong = None if args.fps is None else fps_problem(args.fps)
    if fps_wrong is not None:
        raise ValueError(f"--fps {fps_wrong}")
    jm = get_joint_map(args.joint_map) if args.joint_map else None
    if len(args.inputs) == 1:
        from b2h_robot.formats.datasets import detect_dataset

        ds = detect_dataset(args.inputs[0])
        if ds is not None:
            return _convert_dataset(ds, args)
    if args.fps is not None:
        raise ValueError("--fps resamples the takes of a dataset root; a file keeps its own rate")
    files = _expand(args.inputs)
    if not files:
        raise ValueError("no input files")
    if jm is not None and not any(f.suffix.lower() == ".bvh" for f in files):
        raise ValueError(f"--joint-map {args.joint_map}: maps BVH joints, and none of the {len(files)} input(s) is a "
                         ".bvh file (the others hold canonical or recorded joints already); leave it out")  # fmt: skip
    out = Path(args.out)
    single = len(files) == 1 and not (out.is_dir() or str(args.out).endswith(("/", "\\")))
    if single and out.suffix and out.suffix.lower() != ".npz":
        raise ValueError(f"--out {out}: convert writes canonical clips (.npz), not {out.suffix} files; "
                         f"give a path ending in .npz (or a folder, ending in /)")  # fmt: skip
    if not single:
        if (out.exists() and not out.is_dir()) or (not out.exists() and out.suffix.lower() == ".npz"):
            raise ValueError(f"--out {out}: {len(files)} inputs need an output folder, not a file")
    targets = _targets(files, out, single)
    # no output may be one of the inputs (the same file by any spelling or link): it would be replaced before it
    # is read (an input folder that already holds a clip of the same stem, a folder converted into itself)
    refuse_overwriting_inputs([("--out", t) for t in targets], [("an input", f) for f in files])
    if not single:
        out.mkdir(parents=True, exist_ok=True)
    failures: list[tuple[Path, str]] = []
    written = 0
    it = progress(list(zip(files, targets, strict=True)), total=len(files), desc="convert",
                  disable=args.quiet or len(files) < 2)
    for f, target in it:
        try:
            clip = read_motion(f, jm, partial=args.partial)
            warning = truncation_warning(f, clip)
            if warning:
                print(warning, file=sys.stderr)
            if clip.n_frames == 0:
                raise ClipFormatError(f"{f}: no frames")
            dest = save_clip(clip, target)
            written += 1
            if not args.quiet and len(files) < 2:
                hands = "with hands" if clip.hands is not None else "no hands"
                print(f"{f} -> {dest} ({clip.n_frames} frames, {clip.fps:g} fps, {hands}, "
                      f"from skeleton {clip.meta.get('original_skeleton', 'not recorded in the file')})")
        except ClipFormatError as e:
            failures.append((f, str(e)))
        except OSError as e:
            failures.append((f, f"{f}: {e}"))
        except (ValueError, TypeError, IndexError, KeyError) as e:  # a reader refusing a layout it did not expect
            failures.append((f, f"{f}: {type(e).__name__}: {e}"))
    for _f, msg in failures:
        print(f"b2h-robot convert: {msg}", file=sys.stderr)
    if len(files) > 1 and not args.quiet:
        tail = f"; {len(failures)} failed" if failures else ""
        print(f"converted {written} of {len(files)} files into {out}{tail}")
    return 1 if failures else 0


def _convert_dataset(ds, args: argparse.Namespace) -> int:
    from b2h_robot.train.data_sources import convert_dataset

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: a dataset needs an output folder, not a file")
    print(f"{ds.root}: {ds.info.title}, layout {ds.info.layout}; {len(ds.takes)} takes; licence {ds.info.licence}",
          file=sys.stderr)
    rec = convert_dataset(ds, out, fps=args.fps, quiet=args.quiet)
    if not args.quiet:
        print(f"converted {rec['converted']} takes of {ds.info.key} into {out}/<part>/<speaker>/ "
              f"({len(rec['skipped'])} skipped, listed above and in {out}/split.json); split: {rec['split']}")
    return 0 if rec["converted"] else 1
