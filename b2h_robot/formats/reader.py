"""``read_motion(path)``: any supported motion file -> canonical :class:`~b2h_robot.formats.clip.Clip`.

Dispatch by extension and contents:

* ``.bvh`` -> :mod:`b2h_robot.formats.bvh` + :mod:`b2h_robot.formats.reexpress` (joint map detected
  from the joint names unless one is given);
* ``.npz`` with ``arms`` -> a clip file (:func:`~b2h_robot.formats.clip.load_clip`); with ``poses``
  (or ``pose_body`` + ``pose_hand``) -> SMPL-X / SMPL+H (:mod:`b2h_robot.formats.smplx`);
* ``.mcap`` -> a recording of ROS 2 messages (``record:PATH.mcap``): its input arms and predicted hands
  (:mod:`b2h_robot.formats.ros2_bag`, needs the ``mcap`` extra);
* ``.npy`` / a folder holding ``full_bodies2.npy`` and ``full_hands2.npy`` -> the Body2Hands windows
  concatenated into one clip (window boundaries are discontinuities; ``extra["window"]`` holds each
  frame's window index).

All errors are :class:`~b2h_robot.formats.clip.ClipFormatError` naming the file and the line or key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from b2h_robot.formats.clip import Clip, ClipFormatError, clip_from_arrays, load_npy, read_npz
from b2h_robot.formats.joint_maps import JointMap

SUPPORTED_SUFFIXES = (".bvh", ".npz", ".npy", ".mcap")
B2H_FPS = 30.0


def read_motion(path: str | Path, joint_map: JointMap | str | Path | None = None, *, partial: bool = False) -> Clip:
    """Read a motion file into a canonical clip; ``joint_map`` (a map, built-in name or file) for BVH.

    ``partial``: a truncated or damaged ``.mcap`` recording is read up to the damage (``meta["truncated"]`` says
    how far) instead of being refused; every other damaged file is refused whatever ``partial`` says."""
    path = Path(path)
    if path.is_dir():
        if not (path / "full_bodies2.npy").exists():
            raise ClipFormatError(_folder_without_motion(path))
        return _read_b2h(path)
    if not path.exists():
        raise ClipFormatError(f"{path}: file not found")
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        from b2h_robot.formats.bvh import read_bvh
        from b2h_robot.formats.reexpress import bvh_to_clip

        return bvh_to_clip(read_bvh(path), joint_map)
    if suffix == ".mcap":
        from b2h_robot.formats.ros2_bag import read_mcap_motion

        return read_mcap_motion(path, partial=partial)
    if suffix == ".npz":
        data = read_npz(path)
        if "arms" in data:
            return clip_from_arrays(data, path)
        from b2h_robot.formats.smplx import is_smpl_npz, read_smpl_npz

        if not is_smpl_npz(set(data)):
            raise ClipFormatError(
                f"{path}: neither a clip (key 'arms') nor SMPL-X/SMPL+H parameters (key 'poses'); found {sorted(data)}"
            )
        return read_smpl_npz(path, data)
    if suffix == ".npy":
        if path.name in ("full_bodies2.npy", "full_hands2.npy"):
            return _read_b2h(path.parent)
        shape = load_npy(path, mmap_mode="r").shape
        if len(shape) == 3 and shape[1:] == (21, 3):
            raise ClipFormatError(
                f"{path}: holds hand keypoints {shape}, not joint rotations; it cannot become a clip"
            )
        raise ClipFormatError(
            f"{path}: unknown .npy layout {shape}; only Body2Hands 'full_bodies2.npy' / 'full_hands2.npy' are read"
        )
    raise ClipFormatError(f"{path}: unsupported file type {suffix!r}; expected one of {SUPPORTED_SUFFIXES}")


ACCEPTED_FOLDER = (
    "expected a Body2Hands take folder holding full_bodies2.npy and full_hands2.npy, "
    f"or give one motion file ({', '.join(SUPPORTED_SUFFIXES)}) instead of the folder"
)


def _folder_without_motion(folder: Path) -> str:
    """Why ``folder`` cannot be read as one motion clip, naming what it holds when that helps.  Only lists: the takes
    are named unchecked (checking them is the reader's, when one is given) and nothing is printed."""
    from b2h_robot.formats.body2hands import body2hands_candidates

    nested = body2hands_candidates(folder)
    if nested:
        shown = ", ".join(str(d) for d in nested[:3]) + (", ..." if len(nested) > 3 else "")
        return f"{folder}: a folder of {len(nested)} Body2Hands takes, not one take; give one of them ({shown})"
    try:
        files = sorted(q.name for q in folder.iterdir() if q.is_file() and q.suffix.lower() in SUPPORTED_SUFFIXES)
    except OSError as e:
        return f"{folder}: cannot list this folder ({e})"
    if files:
        shown = ", ".join(files[:3]) + (", ..." if len(files) > 3 else "")
        return (f"{folder}: a folder, not one motion file; it holds {len(files)} motion file(s) ({shown}): "
                "give one of them")
    return f"{folder}: a folder with no motion file; {ACCEPTED_FOLDER}"


def _read_b2h(folder: Path) -> Clip:
    from b2h_robot.formats.body2hands import read_body2hands_dir

    arms, hands = read_body2hands_dir(folder)
    n, t = arms.shape[:2]
    window = np.repeat(np.arange(n, dtype=np.int32), t)
    return Clip(
        fps=B2H_FPS,
        arms=arms.reshape(n * t, *arms.shape[2:]),
        hands=hands.reshape(n * t, *hands.shape[2:]),
        meta={
            "source": "body2hands",
            "source_file": folder.name,
            "original_skeleton": "adam",
            "windows": int(n),
            "window_frames": int(t),
            "note": "Body2Hands windows concatenated; window boundaries are discontinuities",
            "licence": "Body2Hands data: CC BY-NC 4.0",
        },
        extra={"window": window},
    )
