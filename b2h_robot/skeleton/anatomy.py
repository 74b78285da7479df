"""Anatomical finger angles <-> canonical hand joint rotations.

Each finger joint's rotation is written in an anatomical frame ``F`` whose axes are
(twist along the bone, spread in the palm plane, flexion toward the palm):

    R_joint = F @ R_z(flex) @ R_y(spread) @ R_x(twist) @ F.T

so that, for both hands, a positive ``flex`` curls the finger toward the palm and a positive
``spread`` moves it toward the thumb side (for the thumb: away from the index finger, in the palm
plane).  Flexion is the outermost Euler angle, so it is recovered over the full (-pi, pi] range;
spread is recovered within +-pi/2.  The left hand's frames are the mirror images of the right
hand's, so the same angles give mirrored poses.  Angles are in radians; arrays are vectorised over
any leading batch shape.

Finger order in these arrays is anatomical: thumb, index, middle, ring, pinky (FINGERS); joints per
finger are 1 (MCP, thumb CMC), 2 (PIP, thumb MCP), 3 (DIP, thumb IP).
"""

from __future__ import annotations

import numpy as np

from b2h_robot.skeleton.joints import FINGERS, HAND_JOINTS, N_HAND
from b2h_robot.skeleton.rotations import (
    aa_to_matrix,
    check_finite,
    euler_to_matrix,
    finite_matrix_to_euler,
    matrix_to_aa,
)

_THUMB_ANGLE = np.radians(40.0)  # the thumb's rest direction in the palm plane (see hand.py)
_S = np.diag([-1.0, 1.0, 1.0])


def _right_frames() -> np.ndarray:
    """(5, 3, 3) anatomical frames of the right hand in FINGERS order (columns: twist, spread, flex)."""
    frames = np.repeat(np.eye(3)[None], 5, axis=0)
    s, c = np.sin(_THUMB_ANGLE), np.cos(_THUMB_ANGLE)
    frames[0] = np.stack([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]], axis=1)
    return frames


_FRAMES = np.stack([-_S @ _right_frames(), _right_frames()])  # (2 sides, 5 fingers, 3, 3)
_FRAMES_COL = _FRAMES[:, :, None]  # (2, 5, 1, 3, 3): broadcast over a finger's three joints
_FRAMES_T_COL = np.swapaxes(_FRAMES_COL, -1, -2)  # a view (not a contiguous copy): the same matmul bits

#: HAND_JOINTS index of each (finger, joint) pair: (5, 3)
FINGER_JOINT_INDEX = np.array([[HAND_JOINTS.index(f"{f}{k}") for k in (1, 2, 3)] for f in FINGERS])
_FINGER_JOINTS_FLAT = FINGER_JOINT_INDEX.reshape(-1)


def finger_frames(side: int) -> np.ndarray:
    """Anatomical frames (5, 3, 3) of one hand (0 = left, 1 = right), FINGERS order."""
    if side not in (0, 1):
        raise ValueError(f"side: expected 0 (left) or 1 (right), got {side!r}")
    return _FRAMES[side].copy()


def compose_hand(
    side: int,
    flex_rad: np.ndarray,
    spread_rad: np.ndarray | None = None,
    twist_rad: np.ndarray | None = None,
    wrist_aa: np.ndarray | None = None,
) -> np.ndarray:
    """Build a hand pose ``(..., 16, 3)`` from anatomical angles.

    ``flex_rad (..., 5, 3)``, ``spread_rad (..., 5, 3)`` or ``(..., 5)`` (then only joint 1 spreads),
    ``twist_rad (..., 5, 3)``; ``wrist_aa (..., 3)`` the hand relative to the forearm.
    """
    flex = check_finite(flex_rad, "flex_rad")
    if flex.shape[-2:] != (5, 3):
        raise ValueError(f"flex_rad: expected shape (..., 5, 3), got {flex.shape}")
    batch = flex.shape[:-2]
    spread = np.zeros_like(flex)
    if spread_rad is not None:
        sp = check_finite(spread_rad, "spread_rad")
        if sp.shape[-1:] == (5,) and sp.shape[:-1] == batch:
            spread[..., 0] = sp
        else:
            spread = np.broadcast_to(sp, flex.shape).astype(np.float64)
    twist = np.zeros_like(flex)
    if twist_rad is not None:
        twist = np.broadcast_to(check_finite(twist_rad, "twist_rad"), flex.shape)
    local = euler_to_matrix(np.stack([flex, spread, twist], axis=-1), "ZYX")  # (..., 5, 3, 3, 3)
    mats = _FRAMES_COL[side] @ local @ _FRAMES_T_COL[side]
    out = np.zeros(batch + (N_HAND, 3))
    out[..., _FINGER_JOINTS_FLAT, :] = matrix_to_aa(mats).reshape(batch + (15, 3))
    if wrist_aa is not None:
        out[..., 0, :] = check_finite(wrist_aa, "wrist_aa")
    return out


def decompose_hand(hand_aa: np.ndarray, side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`compose_hand`: ``(flex, spread, twist)``, each ``(..., 5, 3)`` radians."""
    hand_aa = check_finite(hand_aa, "hand_aa")
    if hand_aa.shape[-2:] != (N_HAND, 3):
        raise ValueError(f"hand_aa: expected shape (..., {N_HAND}, 3), got {hand_aa.shape}")
    e = _finger_angles(aa_to_matrix(hand_aa[..., _FINGER_JOINTS_FLAT, :]), side)
    return e[..., 0], e[..., 1], e[..., 2]


def finger_angles_from_rotations(local_rot: np.ndarray, side: int) -> np.ndarray:
    """:func:`decompose_hand` from the finite local rotation matrices ``(..., 16, 3, 3)`` (HAND_JOINTS order;
    not checked: keypoint retargeting calls this once per tick on matrices made from checked input).

    Returns ``(..., 5, 3, 3)``: [finger, joint 1..3, (flex, spread, twist)], radians.
    """
    return _finger_angles(local_rot[..., _FINGER_JOINTS_FLAT, :, :], side)


def _finger_angles(m: np.ndarray, side: int) -> np.ndarray:
    """Anatomical angles ``(..., 5, 3, 3)`` of the finite finger joints' matrices ``(..., 15, 3, 3)``
    (FINGER_JOINT_INDEX order)."""
    m = m.reshape(m.shape[:-3] + (5, 3, 3, 3))
    local = _FRAMES_T_COL[side] @ m @ _FRAMES_COL[side]
    return finite_matrix_to_euler(local, "ZYX")


# -- the relaxed hand --------------------------------------------------------------------------------
#
# The natural resting posture of the hand (the pose the fingers fall into when no muscle acts on
# them), used by the runtime wherever the hands must be "at rest": the node's stall-to-rest, the
# out-of-distribution prior (b2h_robot.model.ood) and the "still relaxed hand" evaluation baseline.
# It is defined from published hand anatomy, never fitted to any data set:
#
# - Taylor & Schwarz (1955), "The anatomy and mechanics of the human hand", Artificial Limbs 2(2),
#   22-35, "The resting hand pattern": the fingers are "more and more flexed from index to little
#   finger", the thumb lies against the side of the flexed index as for palmar prehension, and the
#   resting wrist is dorsiflexed (extended).
# - The finger flexion cascade (Asha, Varghese, Srinivasan & Bhojan 2015, Orthop Rheumatol Open
#   Access J 1(1); Varghese et al. 2020, J Clin Diagn Res 14(4):YC01-YC07): at complete rest every
#   finger joint is somewhat flexed, least at the index, increasingly toward the little finger.
# - Lee & Jung (2014), "Flexion and extension angles of resting fingers and wrist", Int J Occup
#   Saf Ergon 20(1):91-101 (goniometry of 16 finger joints and the wrist at rest): the PIP joints
#   are the most flexed finger joints, the thumb's CMC its most flexed joint, and the resting wrist
#   is extended by about 16 degrees with the upper arm hanging (shoulder flexion 0).
#
# The angles below satisfy all three: MCP 20-32 deg, PIP 25-38 deg (largest), DIP 12-18 deg (the
# DIP follows the PIP at about half its angle), each increasing from index to little finger in even
# steps (+4 deg per finger, the cascade); thumb CMC 20 deg (its largest), MCP 10, IP 8 deg: a thumb
# slightly flexed toward the palm, beside the index; wrist 16 deg extension (Lee & Jung's figure),
# no spread or twist.  Per-joint means of the cited studies' tables were not available to us, so
# the exact values within these constraints are our choice; the tests check the constraints.

#: Resting flexion in degrees, FINGERS order (thumb, index, middle, ring, pinky) x joint (1, 2, 3)
RELAXED_FLEX_DEG = np.array(
    [[20.0, 10.0, 8.0], [20.0, 25.0, 12.0], [24.0, 30.0, 14.0], [28.0, 34.0, 16.0], [32.0, 38.0, 18.0]]
)
#: Resting wrist extension (dorsiflexion), degrees (Lee & Jung 2014: about 16 deg, arm hanging)
RELAXED_WRIST_EXTENSION_DEG = 16.0
_MIDDLE = FINGERS.index("middle")


def wrist_flexion_aa(side: int, flex_rad: float) -> np.ndarray:
    """The wrist rotation ``(3,)`` of a pure flexion (positive: toward the palm; negative: extension).

    The wrist's flexion axis is taken parallel to the middle finger's MCP flexion axis.
    """
    if side not in (0, 1):
        raise ValueError(f"side: expected 0 (left) or 1 (right), got {side!r}")
    F = _FRAMES[side][_MIDDLE]
    m = F @ euler_to_matrix(np.array([float(flex_rad), 0.0, 0.0]), "ZYX") @ F.T
    return matrix_to_aa(m)


def relaxed_hand(side: int) -> np.ndarray:
    """The relaxed (resting) pose ``(16, 3)`` of one hand (0 = left, 1 = right); see the notes above."""
    wrist = wrist_flexion_aa(side, -np.radians(RELAXED_WRIST_EXTENSION_DEG))
    return compose_hand(side, np.radians(RELAXED_FLEX_DEG), wrist_aa=wrist)


def relaxed_hands() -> np.ndarray:
    """Both hands relaxed ``(2, 16, 3)`` (left, right), the canonical SMPL-X axis-angle layout."""
    return np.stack([relaxed_hand(0), relaxed_hand(1)])


def flat_hands() -> np.ndarray:
    """Both hands flat ``(2, 16, 3)``: every joint at the canonical rest (zero rotation)."""
    return np.zeros((2, N_HAND, 3))


#: the names :func:`named_shape` knows
NAMED_SHAPES = ("flat", "relaxed", "fist", "point", "open")


def named_shape(name: str, side: int) -> np.ndarray:
    """Hand shapes ``(16, 3)``: ``flat``, ``relaxed`` (:func:`relaxed_hand`), ``fist``, ``point``, ``open``."""
    d = np.radians
    flex = np.zeros((5, 3))
    spread = np.zeros(5)
    if name == "flat":
        pass
    elif name == "relaxed":
        return relaxed_hand(side)
    elif name == "fist":
        flex[1:] = d([[85, 100, 60]] * 4)
        flex[0] = d([20, 30, 25])
        spread[0] = d(-40)
    elif name == "point":
        flex[1] = d([0, 5, 2])
        flex[2:] = d([[85, 100, 60]] * 3)
        flex[0] = d([20, 30, 25])
        spread[0] = d(-40)
    elif name == "open":
        spread[1:] = d([10, 0, -10, -20])
        spread[0] = d(20)
    else:
        raise ValueError(f"unknown hand shape {name!r}; expected flat, relaxed, fist, point or open")
    return compose_hand(side, flex, spread)
