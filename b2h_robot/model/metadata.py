"""The metadata an exported generator carries (ONNX ``metadata_props``), shared by export and runtime.

Every value is a string in the ONNX file; JSON-valued keys are decoded by :func:`decode_metadata`.
"""

from __future__ import annotations

import json
from typing import Any

from b2h_robot.common.rates import fps_problem
from b2h_robot.skeleton import arm_input
from b2h_robot.skeleton.joints import HAND_JOINTS, HANDS, JOINT_LAYOUT_VERSION

MODEL_FORMAT = "b2h-generator-onnx-v1"

INPUT_NAME = "arms_6d"
IMAGE_INPUT_NAME = "image_features"
OUTPUT_NAME = "hands_6d"
#: optional int64 input [1] of a streaming copy: compute only the last this many output frames
OUT_FRAMES_NAME = "out_frames"

KEY_FORMAT = "b2h.format"
KEY_LAYOUT = "b2h.joint_layout_version"
KEY_FPS = "b2h.fps"
KEY_WINDOW = "b2h.window_frames"
KEY_INPUT_LAYOUT = "b2h.input_layout"
KEY_OUTPUT_LAYOUT = "b2h.output_layout"
KEY_IMAGE_DIM = "b2h.image_dim"
KEY_TRAINING_DATA = "b2h.training_data"
KEY_EVAL = "b2h.eval"
KEY_CONFIG = "b2h.config"
#: optional: the window (frames) the streaming node runs the model at, chosen by evaluating the streaming
#: error against the full window (the graph's time axis must then be dynamic); absent = the full window
KEY_STREAM_WINDOW = "b2h.stream_window_frames"
#: The arm input representation (:mod:`b2h_robot.skeleton.arm_input`); absent = ``local6d-v1``.
KEY_ARM_INPUT = "b2h.arm_input"
#: Training-distribution statistics of the network input for the out-of-distribution prior
#: (:class:`b2h_robot.model.ood.OodStats`, JSON).  Optional: a model without it runs with the prior off.
KEY_OOD = "b2h.ood"

_JSON_KEYS = (KEY_INPUT_LAYOUT, KEY_OUTPUT_LAYOUT, KEY_TRAINING_DATA, KEY_EVAL, KEY_CONFIG, KEY_OOD)

SIXD_NOTE = "6D = first two columns of the local rotation matrix, [R[:,0], R[:,1]] (skeleton.rotations)"


def input_layout(window_frames: int, representation: str = arm_input.LEGACY) -> dict[str, Any]:
    return {
        "name": INPUT_NAME,
        "shape": ["batch", window_frames, arm_input.input_dim(representation)],
        "representation": representation,
        "channels": arm_input.CHANNELS[representation],
        "description": arm_input.DESCRIPTIONS[representation],
        "note": "canonical arms: frame SMPL-X (+Y up, body faces +Z, +X = body's left), rest = T-pose, "
        "local joint rotations; converted by b2h_robot.skeleton.arm_input.arms_to_input",
    }


def output_layout(window_frames: int) -> dict[str, Any]:
    return {
        "name": OUTPUT_NAME,
        "shape": ["batch", window_frames, 6 * 2 * len(HAND_JOINTS)],
        "hands": list(HANDS),
        "joints": list(HAND_JOINTS),
        "per_joint": "6D",
        "order": "hand-major: [hand][joint][6]",
        "note": SIXD_NOTE,
    }


def encode_metadata(
    *,
    fps: float,
    window_frames: int,
    image_dim: int,
    training_data: dict[str, Any],
    config: dict[str, Any],
    eval_scores: dict[str, Any] | None = None,
    representation: str = arm_input.LEGACY,
    ood: dict[str, Any] | None = None,
) -> dict[str, str]:
    """The string map written into the ONNX file (``ood``: :meth:`OodStats.to_dict`, omitted when None)."""
    meta = {
        KEY_FORMAT: MODEL_FORMAT,
        KEY_LAYOUT: JOINT_LAYOUT_VERSION,
        KEY_FPS: repr(float(fps)),
        KEY_WINDOW: str(int(window_frames)),
        KEY_IMAGE_DIM: str(int(image_dim)),
        KEY_ARM_INPUT: arm_input.check(representation),
        KEY_INPUT_LAYOUT: json.dumps(input_layout(window_frames, representation)),
        KEY_OUTPUT_LAYOUT: json.dumps(output_layout(window_frames)),
        KEY_TRAINING_DATA: json.dumps(training_data, sort_keys=True),
        KEY_CONFIG: json.dumps(config, sort_keys=True),
        KEY_EVAL: json.dumps(eval_scores or {}, sort_keys=True),
    }
    if ood is not None:
        meta[KEY_OOD] = json.dumps(ood)
    return meta


def decode_metadata(raw: dict[str, str], where: str) -> dict[str, Any]:
    """Parse and check the map read from an ONNX file; errors name the file and the key."""
    if raw.get(KEY_FORMAT) != MODEL_FORMAT:
        raise ValueError(
            f"{where}: metadata {KEY_FORMAT!r} is {raw.get(KEY_FORMAT)!r}, expected {MODEL_FORMAT!r} "
            "(not a b2h-robot generator; convert official checkpoints with `b2h-robot import-official`)"
        )
    if raw.get(KEY_LAYOUT) != JOINT_LAYOUT_VERSION:
        raise ValueError(
            f"{where}: metadata {KEY_LAYOUT!r} is {raw.get(KEY_LAYOUT)!r}, but this b2h-robot uses "
            f"{JOINT_LAYOUT_VERSION!r}; re-export the model with this version"
        )
    out: dict[str, Any] = {}
    for k, v in raw.items():
        if k in _JSON_KEYS:
            try:
                out[k] = json.loads(v)
            except json.JSONDecodeError as e:
                raise ValueError(f"{where}: metadata {k!r} is not valid JSON ({e})") from None
        else:
            out[k] = v
    for k, conv in ((KEY_FPS, float), (KEY_WINDOW, int), (KEY_IMAGE_DIM, int)):
        try:
            out[k] = conv(raw[k])
        except KeyError:
            raise ValueError(f"{where}: metadata {k!r} is missing") from None
        except ValueError:
            raise ValueError(f"{where}: metadata {k!r} = {raw[k]!r} is not a valid {conv.__name__}") from None
    problem = fps_problem(out[KEY_FPS])  # NaN, 0, 1e6: refused here, not as a failure deep in a command
    if problem is not None:
        raise ValueError(f"{where}: metadata {KEY_FPS!r} {problem}")
    out[KEY_ARM_INPUT] = raw.get(KEY_ARM_INPUT, arm_input.LEGACY)
    if out[KEY_ARM_INPUT] not in arm_input.names():
        raise ValueError(
            f"{where}: metadata {KEY_ARM_INPUT!r} = {out[KEY_ARM_INPUT]!r} is unknown to this b2h-robot "
            f"(it knows {list(arm_input.names())}); upgrade b2h-robot"
        )
    if out[KEY_WINDOW] <= 0 or out[KEY_WINDOW] % 4:
        raise ValueError(f"{where}: metadata {KEY_WINDOW!r} = {out[KEY_WINDOW]} invalid (a positive multiple of 4)")
    if KEY_STREAM_WINDOW in raw:
        try:
            sw = int(raw[KEY_STREAM_WINDOW])
        except ValueError:
            raw_sw = raw[KEY_STREAM_WINDOW]
            raise ValueError(f"{where}: metadata {KEY_STREAM_WINDOW!r} = {raw_sw!r} is not a valid int") from None
        if sw <= 0 or sw % 4 or sw > out[KEY_WINDOW]:
            raise ValueError(f"{where}: metadata {KEY_STREAM_WINDOW!r} = {sw} invalid "
                             f"(a positive multiple of 4, at most the window {out[KEY_WINDOW]})")  # fmt: skip
        out[KEY_STREAM_WINDOW] = sw
    return out
