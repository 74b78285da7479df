"""The generator's arm input representations: canonical arm rotations -> network input channels.

A model file names the representation it was trained on (ONNX metadata ``b2h.arm_input``); the
runtime (:class:`b2h_robot.model.HandGenerator`), the training windows and the evaluation all convert
arms through :func:`arms_to_input`, so the three can never disagree.

``local6d-v1`` (36 channels)
    The paper's input: the six local joint rotations (``left_collar, right_collar, left_shoulder,
    right_shoulder, left_elbow, right_elbow``) in 6D, the first two columns of each rotation matrix.
    Models converted from the official Body2Hands checkpoint and the models shipped before
    December 2026 use it (a file without the key is ``local6d-v1``).  It depends on how a rig splits
    the raising of the upper arm between collar and shoulder, and on how the rig's joint frames
    are twisted about the bones: the same motion on two rigs gives two different inputs.

``bonedirs-v1`` (12 channels)
    Rig-invariant: per arm, the unit direction of the upper arm (shoulder -> elbow) and of the
    forearm (elbow -> wrist) in the torso frame (SMPL-X axes: +X the body's left, +Y up, +Z
    forward).  Only the composed rotations enter (``R_collar R_shoulder`` for the upper arm,
    ``R_collar R_shoulder R_elbow`` for the forearm) and only the bones' directions are kept, so a
    different collar/shoulder split of the same upper-arm orientation, or a rig whose joint frames
    are twisted about the bone (compensated in the child joint), gives the same input.  What it
    gives up: the collar's own displacement of the shoulder point (a shrug of about 2 cm) and the
    twist of the forearm about its own axis, which the six arm joints do not carry reliably across
    rigs anyway.  Channel order: ``[upper_left(3), upper_right(3), fore_left(3), fore_right(3)]``.
"""

from __future__ import annotations

import numpy as np

from b2h_robot.skeleton.joints import ARM_JOINTS, N_ARM
from b2h_robot.skeleton.rotations import (
    aa_to_6d,
    check_finite,
    finite_aa_to_matrix,
    finite_unit_quat_to_matrix,
    unit_quat_to_aa,
)

LOCAL6D = "local6d-v1"
BONEDIRS = "bonedirs-v1"
#: The representation of a model file that does not name one (files written before the key existed).
LEGACY = LOCAL6D
#: What new training runs use.
DEFAULT = BONEDIRS

_DIMS = {LOCAL6D: 6 * N_ARM, BONEDIRS: 12}

#: Rest (T-pose) direction of each arm's bones in the torso frame: left arm along +X, right along -X.
_REST_DIR = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
_COLLAR = (ARM_JOINTS.index("left_collar"), ARM_JOINTS.index("right_collar"))
_SHOULDER = (ARM_JOINTS.index("left_shoulder"), ARM_JOINTS.index("right_shoulder"))
_ELBOW = (ARM_JOINTS.index("left_elbow"), ARM_JOINTS.index("right_elbow"))

CHANNELS = {
    LOCAL6D: [f"{j}.6d[{k}]" for j in ARM_JOINTS for k in range(6)],
    BONEDIRS: [
        f"{bone}_{side}.{ax}" for bone in ("upper_arm", "forearm") for side in ("left", "right") for ax in "xyz"
    ],
}

DESCRIPTIONS = {
    LOCAL6D: "6 local arm joint rotations (collar, shoulder, elbow per side) in 6D = first two matrix columns",
    BONEDIRS: (
        "per arm, unit directions of the upper arm (R_collar R_shoulder x_rest) and the forearm "
        "(R_collar R_shoulder R_elbow x_rest) in the torso frame; x_rest = +X (left), -X (right)"
    ),
}


def names() -> tuple[str, ...]:
    """The representations this runtime knows."""
    return tuple(_DIMS)


def check(name: str) -> str:
    """``name`` if known, else a ValueError that lists the known ones."""
    if name not in _DIMS:
        raise ValueError(f"arm input representation {name!r} is unknown; this version knows {list(_DIMS)}")
    return name


def input_dim(name: str) -> int:
    """Network input channels of representation ``name``."""
    return _DIMS[check(name)]


def arms_to_input(arms_aa: np.ndarray, name: str) -> np.ndarray:
    """``(T, 6, 3)`` canonical axis-angle arms -> ``(T, input_dim(name))`` float32 network input."""
    arms = np.asarray(arms_aa, dtype=np.float64)
    if arms.ndim != 3 or arms.shape[1:] != (N_ARM, 3):
        raise ValueError(f"arms: expected shape (T, {N_ARM}, 3) axis-angle, got {arms.shape}")
    if check(name) == LOCAL6D:
        return aa_to_6d(arms).reshape(arms.shape[0], 6 * N_ARM).astype(np.float32)
    return finite_arms_to_input(check_finite(arms, "aa"), name)


# ARM_JOINTS is (collar, shoulder, elbow) x (left, right), so (T, 6) -> (T, 3, 2) is a view
assert (_COLLAR, _SHOULDER, _ELBOW) == ((0, 1), (2, 3), (4, 5)), ARM_JOINTS
#: The rest direction's sign per side: the bone directions are the first matrix column times it.
_SIDE_SIGN = _REST_DIR[:, :1]


def finite_arms_to_input(arms: np.ndarray, name: str) -> np.ndarray:
    """:func:`arms_to_input` of a finite float64 ``(T, 6, 3)`` array, without the checks (hot paths).

    ``bonedirs-v1``: the same values in fewer numpy calls (the joint pairs as views, the rest directions
    ``(+-1, 0, 0)`` as the first column times the sign)."""
    if name != BONEDIRS:
        return arms_to_input(arms, name)
    return _bonedirs_from_matrices(finite_aa_to_matrix(arms))


def finite_arm_quats_to_input(arms_q: np.ndarray, name: str) -> np.ndarray:
    """:func:`finite_arms_to_input` of the same arms as finite unit quaternions ``(T, 6, 4)`` (x, y, z, w), not
    checked: the streaming node's window, whose resampled arms are quaternions.  ``bonedirs-v1`` straight from
    the quaternions' matrices (equal to the axis-angle path to float64 rounding); other representations
    through axis-angle."""
    if name != BONEDIRS:
        return arms_to_input(unit_quat_to_aa(arms_q), name)
    return _bonedirs_from_matrices(finite_unit_quat_to_matrix(arms_q))


def _bonedirs_from_matrices(mats: np.ndarray) -> np.ndarray:
    """``bonedirs-v1`` ``(T, 12)`` float32 of the arms' local rotation matrices ``(T, 6, 3, 3)``."""
    t = mats.shape[0]
    m = mats.reshape(t, 3, 2, 3, 3)  # (T, joint, side, 3, 3)
    bones = np.empty((t, 2, 2, 3, 3))  # (T, bone, side, 3, 3)
    upper = np.matmul(m[:, 0], m[:, 1], out=bones[:, 0])  # upper-arm orientation in the torso frame
    np.matmul(upper, m[:, 2], out=bones[:, 1])  # the forearm's
    out = np.empty((t, 12), dtype=np.float32)  # (T, bone, side, xyz) flattened
    np.multiply(bones[..., 0], _SIDE_SIGN, out=out.reshape(t, 2, 2, 3), casting="same_kind")
    return out
