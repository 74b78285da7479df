"""Intuitive arm, wrist and hand parameters -> canonical axis-angle poses (vectorised).

Arm parameters are written for the LEFT arm in the canonical frame (+Y up, body faces +Z, +X is the
body's left); the right arm takes the same parameters and is mirrored with
:func:`b2h_robot.skeleton.hand.mirror_aa`, so equal values give mirror-image poses.

Arm channels (degrees), :data:`ARM_CHANNELS` order:

``collar_raise``  shrug: the collar bone turned up (+) about +Z
``collar_fwd``    protraction: the collar bone turned forward (+) toward +Z
``elev``          elevation of the upper arm from hanging straight down (0) to horizontal (90)
``azim``          plane of elevation: 0 = sideways (abduction), 90 = straight forward (flexion)
``humeral``       internal (+) / external (-) rotation of the upper arm about its own axis; with the
                  elbow bent, internal rotation swings the forearm across the front of the body
``elbow``         elbow flexion (0 = straight); the forearm bends toward the front
``pron``          forearm pronation (+, palm turns down) / supination (-, palm up) from the neutral
                  "handshake" orientation (palm facing the body's midline when the forearm points
                  forward); split equally between the elbow twist and the hand's wrist twist
``wrist_flex``    wrist flexion (+, toward the palm) / extension (-)
``wrist_dev``     radial (+, toward the thumb) / ulnar (-) deviation

Hand channels: 15 finger flexions (FINGERS order thumb, index, middle, ring, pinky; joints 1, 2, 3)
then 5 spreads of joint 1, in degrees, as :func:`b2h_robot.skeleton.anatomy.compose_hand` takes them.
"""

from __future__ import annotations

import numpy as np

from b2h_robot.skeleton.anatomy import RELAXED_FLEX_DEG, compose_hand
from b2h_robot.skeleton.body import ARM_OFFSETS_LEFT_M
from b2h_robot.skeleton.hand import mirror_aa
from b2h_robot.skeleton.rotations import aa_to_matrix, axis_rotation, matrix_to_aa

ARM_CHANNELS: tuple[str, ...] = (
    "collar_raise",
    "collar_fwd",
    "elev",
    "azim",
    "humeral",
    "elbow",
    "pron",
    "wrist_flex",
    "wrist_dev",
)
N_ARM_CH = len(ARM_CHANNELS)
A = {name: i for i, name in enumerate(ARM_CHANNELS)}
N_HAND_CH = 20  # 15 flexions + 5 spreads

#: Fraction of the forearm pronation carried by the elbow twist (the rest is in the hand's wrist).
PRON_ELBOW_FRACTION = 0.5

#: Anatomical limits applied to every generated hand (degrees): joint 1, 2, 3 flexion and spread.
FLEX_MIN_DEG = np.array([[-10.0, -10.0, 0.0]] * 5)
FLEX_MAX_DEG = np.array([[60.0, 70.0, 70.0]] + [[95.0, 100.0, 80.0]] * 4)  # thumb row first
SPREAD_MIN_DEG = np.array([-45.0, -20.0, -12.0, -15.0, -25.0])
SPREAD_MAX_DEG = np.array([35.0, 25.0, 12.0, 15.0, 20.0])


def _rot(axis: str, deg: np.ndarray) -> np.ndarray:
    return axis_rotation(axis, np.radians(deg))


def arm_matrices(params_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """LEFT-arm parameters ``(..., 9)`` -> local rotation matrices (collar, shoulder, elbow, wrist)."""
    p = np.asarray(params_deg, dtype=np.float64)
    collar = _rot("Z", p[..., A["collar_raise"]]) @ _rot("Y", -p[..., A["collar_fwd"]])
    az = np.radians(p[..., A["azim"]])
    elev = np.radians(p[..., A["elev"]])
    axis = np.stack([-np.sin(az), np.zeros_like(az), np.cos(az)], axis=-1)  # elevation axis of the plane
    swing = aa_to_matrix(axis * elev[..., None])
    hang = _rot("Z", np.full(p.shape[:-1], -90.0))
    shoulder_global = swing @ hang @ _rot("X", p[..., A["humeral"]])
    shoulder = np.swapaxes(collar, -1, -2) @ shoulder_global
    pron = p[..., A["pron"]]
    elbow = _rot("Y", -p[..., A["elbow"]]) @ _rot("X", PRON_ELBOW_FRACTION * pron)
    wrist = (
        _rot("X", (1.0 - PRON_ELBOW_FRACTION) * pron)
        @ _rot("Z", -p[..., A["wrist_flex"]])
        @ _rot("Y", -p[..., A["wrist_dev"]])
    )
    return collar, shoulder, elbow, wrist


def arms_and_wrists_aa(params_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both arms' parameters ``(..., 2, 9)`` (index 0 left, 1 right) -> ``arms (..., 6, 3)``, ``wrists (..., 2, 3)``.

    Arms come in ARM_JOINTS order (left_collar, right_collar, left_shoulder, right_shoulder,
    left_elbow, right_elbow); the wrists are the hands' ``wrist`` joint (hand relative to forearm).
    """
    p = np.asarray(params_deg, dtype=np.float64)
    if p.shape[-2:] != (2, N_ARM_CH):
        raise ValueError(f"params_deg: expected shape (..., 2, {N_ARM_CH}), got {p.shape}")
    collar, shoulder, elbow, wrist = arm_matrices(p)  # each (..., 2, 3, 3), built as left arms
    aa = [matrix_to_aa(m) for m in (collar, shoulder, elbow, wrist)]  # (..., 2, 3)
    aa = [np.stack([a[..., 0, :], mirror_aa(a[..., 1, :])], axis=-2) for a in aa]
    arms = np.concatenate(aa[:3], axis=-2)  # (..., 6, 3): collars, shoulders, elbows (left, right)
    return arms, aa[3]


def wrist_positions_m(params_deg: np.ndarray) -> np.ndarray:
    """Wrist positions ``(..., 2, 3)`` (metres, spine3 frame) of both arms' parameters ``(..., 2, 9)``.

    The same forward kinematics as :func:`b2h_robot.skeleton.body.arm_fk` (same offsets), computed
    straight from the rotation matrices: the right arm is the left-arm chain mirrored in X.
    """
    p = np.asarray(params_deg, dtype=np.float64)
    collar, shoulder, elbow, _ = arm_matrices(p)
    off_collar, off_shoulder, off_elbow, off_wrist = ARM_OFFSETS_LEFT_M
    g_shoulder = collar @ shoulder
    g_elbow = g_shoulder @ elbow
    pos = off_collar + collar @ off_shoulder + g_shoulder @ off_elbow + g_elbow @ off_wrist
    pos[..., 1, 0] *= -1.0
    return pos


def clamp_hand_params(hand_deg: np.ndarray) -> np.ndarray:
    """Clip hand channels ``(..., 20)`` to the anatomical limits above."""
    h = np.array(hand_deg, dtype=np.float64, copy=True)
    flex = h[..., :15].reshape(h.shape[:-1] + (5, 3))
    h[..., :15] = np.clip(flex, FLEX_MIN_DEG, FLEX_MAX_DEG).reshape(h.shape[:-1] + (15,))
    h[..., 15:] = np.clip(h[..., 15:], SPREAD_MIN_DEG, SPREAD_MAX_DEG)
    return h


def hands_aa(hand_deg: np.ndarray, wrists_aa: np.ndarray) -> np.ndarray:
    """Hand channels ``(..., 2, 20)`` (degrees) and wrists ``(..., 2, 3)`` -> hands ``(..., 2, 16, 3)``."""
    h = np.asarray(hand_deg, dtype=np.float64)
    if h.shape[-2:] != (2, N_HAND_CH):
        raise ValueError(f"hand_deg: expected shape (..., 2, {N_HAND_CH}), got {h.shape}")
    out = []
    for side in (0, 1):
        flex = np.radians(h[..., side, :15]).reshape(h.shape[:-2] + (5, 3))
        spread = np.radians(h[..., side, 15:])
        out.append(compose_hand(side, flex, spread, wrist_aa=wrists_aa[..., side, :]))
    return np.stack(out, axis=-3)


# ---------------------------------------------------------------------------------------------
# Hand shape library (degrees).  Rows: thumb, index, middle, ring, pinky; joints 1, 2, 3; then the
# five joint-1 spreads (+ toward the thumb; for the thumb, away from the index in the palm plane).


def _shape(flex: list[list[float]], spread: list[float]) -> np.ndarray:
    return np.concatenate([np.asarray(flex, dtype=np.float64).reshape(15), np.asarray(spread, dtype=np.float64)])


HAND_SHAPES: dict[str, np.ndarray] = {
    # at rest: the published resting hand of skeleton.anatomy (the one relaxed hand of the project: a flexion
    # cascade toward the little finger, the thumb beside the index), no spread
    "relaxed": _shape(RELAXED_FLEX_DEG.tolist(), [0, 0, 0, 0, 0]),
    # presenting / open palm: fingers straight and spread, thumb out
    "open": _shape([[0, 5, 5], [5, 5, 3], [4, 4, 2], [5, 5, 3], [6, 6, 3]], [28, 12, 0, -8, -16]),
    # flat blade (iconic: cutting, levels, walls)
    "flat": _shape([[5, 5, 3], [2, 2, 1], [2, 2, 1], [2, 2, 1], [3, 3, 1]], [5, 2, 0, -2, -3]),
    # deictic: index extended, the others curled, thumb over them
    "point": _shape([[25, 30, 25], [0, 4, 2], [80, 95, 55], [85, 100, 60], [85, 100, 60]], [-35, 0, -2, -4, -6]),
    # loose fist (emphatic beats)
    "fist": _shape([[20, 30, 25], [75, 88, 50], [78, 92, 52], [80, 94, 54], [82, 96, 55]], [-35, 0, 0, 0, 0]),
    # cupped: holding a ball (iconic)
    "cup": _shape([[25, 20, 15], [30, 35, 20], [32, 38, 22], [34, 40, 22], [36, 42, 24]], [15, 6, 0, -5, -10]),
    # precision grip: thumb and index tips meet (iconic "small", metaphoric "exactly")
    "pinch": _shape([[22, 20, 15], [32, 45, 27], [30, 40, 20], [35, 45, 25], [40, 50, 28]], [-28, 0, 0, -2, -4]),
    # spread claw (iconic: grabbing, shapes)
    "claw": _shape([[15, 25, 20], [15, 55, 45], [15, 55, 45], [15, 55, 45], [15, 55, 45]], [20, 10, 0, -8, -15]),
    # hands clasped or holding each other (adaptor, clasped rest)
    "clasp": _shape([[20, 20, 15], [50, 55, 30], [52, 58, 32], [54, 60, 34], [56, 62, 34]], [0, -2, 0, 2, 4]),
    # "grappolo": fingertips converge toward the thumb (beats)
    "purse": _shape([[30, 25, 20], [35, 35, 20], [36, 36, 20], [38, 38, 22], [40, 40, 22]], [-20, -6, 0, 5, 10]),
    # beat with a leading index
    "index_lead": _shape([[15, 20, 15], [10, 15, 8], [40, 50, 28], [45, 55, 30], [50, 60, 32]], [-5, 2, 0, -2, -4]),
    # lying on the belly: nearly flat, slightly curved
    "belly": _shape([[8, 10, 8], [8, 10, 5], [9, 11, 5], [10, 12, 6], [12, 14, 7]], [8, 3, 0, -3, -6]),
}
SHAPE_NAMES: tuple[str, ...] = tuple(HAND_SHAPES)

#: Hand-shape families a speaker's habits are drawn from, per gesture role.
BEAT_SHAPES: tuple[str, ...] = ("relaxed", "purse", "index_lead", "fist", "open")
ICONIC_SHAPES: tuple[str, ...] = ("cup", "flat", "pinch", "claw")
