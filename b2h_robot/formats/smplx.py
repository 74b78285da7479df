"""SMPL-X and SMPL+H parameter files (``.npz``, e.g. AMASS, BEAT2) -> canonical clips.

The canonical convention *is* SMPL-X's (docs/conventions.md), so the arm and hand joint rotations are
taken exactly as stored: arms = SMPL-X body joints 13, 14, 16, 17, 18, 19; wrist = joint 20 (left) /
21 (right); fingers = the 15 hand joints of each hand, whose SMPL-X order (index, middle, pinky,
ring, thumb) is the canonical :data:`~b2h_robot.skeleton.joints.FINGER_JOINTS` order.

``poses`` (T, 165) or (T, 55, 3) is SMPL-X (55 joints: 22 body, jaw, 2 eyes, 15 + 15 hand joints);
(T, 156) or (T, 52, 3) is SMPL+H (52 joints: 22 body, 15 + 15 hand joints).  AMASS-style split keys
(``pose_body`` (T, 63) + ``pose_hand`` (T, 90)) are accepted too.  The frame rate comes from
``mocap_framerate`` or ``mocap_frame_rate`` (or ``fps``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from b2h_robot.formats.clip import Clip, ClipFormatError, check_fps, read_npz
from b2h_robot.skeleton.joints import ARM_SMPLX_INDEX, SMPLX_LEFT_WRIST, SMPLX_RIGHT_WRIST

_FPS_KEYS = ("mocap_framerate", "mocap_frame_rate", "fps", "frame_rate")
#: joints in a ``poses`` vector -> (model name, first left-hand joint, first right-hand joint)
_LAYOUTS = {55: ("smplx", 25, 40), 52: ("smplh", 22, 37)}


def is_smpl_npz(keys: set[str]) -> bool:
    return "poses" in keys or {"pose_body", "pose_hand"} <= keys


def smpl_poses_to_clip(poses: np.ndarray, fps: float, where: str, meta: dict | None = None) -> Clip:
    fps = check_fps(fps, where, "fps")
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim == 2 and poses.shape[1] % 3 == 0:
        poses = poses.reshape(poses.shape[0], -1, 3)
    if poses.ndim != 3 or poses.shape[2] != 3 or poses.shape[1] not in _LAYOUTS:
        raise ClipFormatError(
            f"{where}: key 'poses' must have shape (T, 165) / (T, 55, 3) for SMPL-X or (T, 156) / (T, 52, 3) "
            f"for SMPL+H, got {poses.shape}"
        )
    if not np.all(np.isfinite(poses)):
        f = int(np.argwhere(~np.isfinite(poses))[0, 0])
        raise ClipFormatError(f"{where}: key 'poses' holds non-finite values (first at frame {f})")
    model, lh, rh = _LAYOUTS[poses.shape[1]]
    arms = poses[:, list(ARM_SMPLX_INDEX)]
    hands = np.empty((poses.shape[0], 2, 16, 3))
    hands[:, 0, 0] = poses[:, SMPLX_LEFT_WRIST]
    hands[:, 1, 0] = poses[:, SMPLX_RIGHT_WRIST]
    hands[:, 0, 1:] = poses[:, lh : lh + 15]
    hands[:, 1, 1:] = poses[:, rh : rh + 15]
    m = {"source": model, "original_skeleton": model, "licence": "that of the source file (not known to the converter)"}
    m.update(meta or {})
    return Clip(fps=fps, arms=arms.astype(np.float32), hands=hands.astype(np.float32), meta=m)


def read_smpl_npz(path: str | Path, data: dict[str, np.ndarray] | None = None) -> Clip:
    """Read an SMPL-X / SMPL+H ``.npz``; errors name the file and the key."""
    path = Path(path)
    if data is None:
        data = read_npz(path)
    keys = set(data)
    fps = None
    for k in _FPS_KEYS:
        if k in data:
            arr = np.asarray(data[k])
            if arr.size != 1:
                raise ClipFormatError(f"{path}: key {k!r} must be a scalar number, got shape {arr.shape}")
            fps = check_fps(arr, str(path), f"key {k!r}")
            break
    if fps is None:
        raise ClipFormatError(f"{path}: missing key 'mocap_framerate' or 'mocap_frame_rate' (found {sorted(keys)})")
    if "poses" in data:
        poses = np.asarray(data["poses"])
    elif {"pose_body", "pose_hand"} <= keys:
        pb, ph = np.asarray(data["pose_body"]), np.asarray(data["pose_hand"])
        root = np.asarray(data.get("root_orient", np.zeros((pb.shape[0], 3))))
        if pb.ndim != 2 or pb.shape[1] != 63 or ph.ndim != 2 or ph.shape[1] != 90 or len(ph) != len(pb):
            raise ClipFormatError(
                f"{path}: keys 'pose_body' (T, 63) and 'pose_hand' (T, 90) expected, got {pb.shape} and {ph.shape}"
            )
        poses = np.concatenate([root.reshape(len(pb), 3), pb, ph], axis=1)
    else:
        raise ClipFormatError(f"{path}: missing key 'poses' (found {sorted(keys)})")
    gender = data.get("gender")
    meta = {"source_file": path.name}
    if gender is not None:
        meta["gender"] = str(np.asarray(gender))
    return smpl_poses_to_clip(poses, fps, str(path), meta)
