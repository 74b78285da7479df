"""The rig-invariant arm input: the same arm motion, expressed by two rigs, gives the same hands.

Two ways rigs differ while describing the same motion:
- the collar/shoulder split: how much of the upper arm's raise a rig puts into the collar
  (``R_c' = R_c Q``, ``R_s' = Q^-1 R_s``, any Q, varying over time);
- twisted joint frames (a different rest offset about the bone): the shoulder's frame turned about
  the upper arm (``R_s' = R_s T``, compensated by its child, ``R_e' = T^-1 R_e``), and the elbow's
  frame turned about the forearm (``R_e' = R_e T'``).
Tolerance: 1e-5 on the network input, 1e-4 rad on the hands (float32 inference).
"""

from __future__ import annotations

import numpy as np
import pytest

from b2h_robot.skeleton import arm_input
from b2h_robot.skeleton.joints import ARM_JOINTS
from b2h_robot.skeleton.rotations import aa_to_matrix, axis_rotation, matrix_to_aa, rotation_angle
from b2h_robot.synth.generator import generate_clip
from b2h_robot.synth.styles import sample_styles

torch = pytest.importorskip("torch")

LC, RC = ARM_JOINTS.index("left_collar"), ARM_JOINTS.index("right_collar")
LS, RS = ARM_JOINTS.index("left_shoulder"), ARM_JOINTS.index("right_shoulder")
LE, RE = ARM_JOINTS.index("left_elbow"), ARM_JOINTS.index("right_elbow")


def _arms(seconds: float = 6.0) -> np.ndarray:
    clip = generate_clip(sample_styles(1, 3)[0], seconds, 4)
    return clip.arms.astype(np.float64)


def _other_rig(arms: np.ndarray, seed: int = 0) -> np.ndarray:
    """The same motion on a rig with another collar/shoulder split and twisted joint frames."""
    rng = np.random.default_rng(seed)
    m = aa_to_matrix(arms)
    t = arms.shape[0]
    out = m.copy()
    for c, s, e in ((LC, LS, LE), (RC, RS, RE)):
        # a split that changes over time: 10..40 deg of extra collar raise about a random axis
        axis = rng.normal(size=3)
        angle = np.deg2rad(10 + 30 * (0.5 + 0.5 * np.sin(np.linspace(0, 6, t))))
        q = aa_to_matrix((axis / np.linalg.norm(axis))[None] * angle[:, None])
        # the bones lie along the X axis at rest: a twist about the bone is a rotation about X
        twist_s = axis_rotation("X", np.deg2rad(rng.uniform(-60, 60)))  # shoulder frame about the upper arm
        twist_e = axis_rotation("X", np.deg2rad(rng.uniform(-60, 60)))  # elbow frame about the forearm
        out[:, c] = m[:, c] @ q
        out[:, s] = np.swapaxes(q, -1, -2) @ m[:, s] @ twist_s
        out[:, e] = twist_s.T @ m[:, e] @ twist_e
    return matrix_to_aa(out)


def _model(tmp_path, representation: str):
    from b2h_robot.model import HandGenerator
    from b2h_robot.train.export import export_standardised
    from b2h_robot.train.nets import Generator, GeneratorConfig, StandardisedGenerator

    torch.manual_seed(0)
    c = arm_input.input_dim(representation)
    gen = Generator(GeneratorConfig(in_dim=c, size=32, dropout=0.0)).eval()
    model = StandardisedGenerator(gen, torch.zeros(c), torch.full((c,), 0.3), torch.zeros(192), torch.ones(192) * 0.2)
    path = export_standardised(model.eval(), tmp_path / f"{representation}.onnx", fps=30.0, window_frames=64,
                               training_data={}, representation=representation)
    return HandGenerator(path)


def test_the_other_rig_really_differs():
    arms = _arms()
    other = _other_rig(arms)
    assert np.rad2deg(rotation_angle(aa_to_matrix(other[:, LC]).swapaxes(-1, -2) @ aa_to_matrix(arms[:, LC]))).min() > 5
    d6 = np.abs(arm_input.arms_to_input(arms, arm_input.LOCAL6D) - arm_input.arms_to_input(other, arm_input.LOCAL6D))
    assert d6.max() > 0.3  # the paper's local-rotation input sees two different motions


def test_bonedirs_input_is_rig_invariant():
    arms = _arms()
    a = arm_input.arms_to_input(arms, arm_input.BONEDIRS)
    b = arm_input.arms_to_input(_other_rig(arms, seed=1), arm_input.BONEDIRS)
    assert a.shape == (arms.shape[0], 12) and a.dtype == np.float32
    np.testing.assert_allclose(a, b, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(a.reshape(-1, 4, 3), axis=-1), 1.0, atol=1e-6)


def test_rest_pose_directions():
    x = arm_input.arms_to_input(np.zeros((1, 6, 3)), arm_input.BONEDIRS)[0]
    np.testing.assert_allclose(x, [1, 0, 0, -1, 0, 0, 1, 0, 0, -1, 0, 0], atol=1e-7)
    # elbow bent 90 deg about +Y (left arm): the forearm turns from +X to -Z (y-rotation: x -> -z)
    arms = np.zeros((1, 6, 3))
    arms[0, LE] = [0, np.pi / 2, 0]
    x = arm_input.arms_to_input(arms, arm_input.BONEDIRS)[0]
    np.testing.assert_allclose(x[6:9], [0, 0, -1], atol=1e-6)


def test_same_hands_from_two_rigs(tmp_path):
    arms = _arms()
    other = _other_rig(arms, seed=2)
    inv = _model(tmp_path, arm_input.BONEDIRS)
    assert inv.arm_input == arm_input.BONEDIRS and inv.in_dim == 12
    np.testing.assert_allclose(inv.predict_long(arms), inv.predict_long(other), atol=1e-4)
    legacy = _model(tmp_path, arm_input.LOCAL6D)
    assert np.abs(legacy.predict_long(arms) - legacy.predict_long(other)).max() > 1e-2  # the test could fail


def test_unknown_representation_is_a_clear_error():
    with pytest.raises(ValueError, match="arm input representation 'quat-v9' is unknown"):
        arm_input.arms_to_input(np.zeros((2, 6, 3)), "quat-v9")
    with pytest.raises(ValueError, match=r"expected shape \(T, 6, 3\)"):
        arm_input.arms_to_input(np.zeros((2, 5, 3)), arm_input.BONEDIRS)


def test_model_file_without_the_key_is_legacy(tmp_path):
    from b2h_robot.model import metadata as md

    path = _model(tmp_path, arm_input.LOCAL6D).path
    import onnx

    proto = onnx.load(str(path))
    keep = [p for p in proto.metadata_props if p.key != md.KEY_ARM_INPUT]
    del proto.metadata_props[:]
    proto.metadata_props.extend(keep)
    onnx.save(proto, str(tmp_path / "old.onnx"))
    from b2h_robot.model import HandGenerator

    assert HandGenerator(tmp_path / "old.onnx").arm_input == arm_input.LOCAL6D


def _bonedirs_by_definition(arms: np.ndarray) -> np.ndarray:
    """bonedirs-v1 written out: the composed rotations by joint name, times the rest directions."""
    m = aa_to_matrix(arms)
    j = {name: m[:, i] for i, name in enumerate(ARM_JOINTS)}
    rest = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    cols = []
    for bone in ("upper", "fore"):
        for s, side in enumerate(("left", "right")):
            r = j[f"{side}_collar"] @ j[f"{side}_shoulder"]
            if bone == "fore":
                r = r @ j[f"{side}_elbow"]
            cols.append(np.einsum("tij,j->ti", r, rest[s]))
    return np.concatenate(cols, axis=1).astype(np.float32)


@pytest.mark.parametrize("scale", [0.0, 1e-5, 0.5, 3.0])
def test_unchecked_bonedirs_input_is_the_definition_exactly(scale):
    rng = np.random.default_rng(11)
    arms = rng.normal(0, scale, (32, 6, 3))
    want = _bonedirs_by_definition(arms)
    b = arm_input.BONEDIRS
    for got in (arm_input.arms_to_input(arms, b), arm_input.finite_arms_to_input(arms, b)):
        assert got.dtype == np.float32 and got.shape == (32, 12)
        assert np.array_equal(got, want)
    local = arm_input.finite_arms_to_input(arms, arm_input.LOCAL6D)
    assert np.array_equal(local, arm_input.arms_to_input(arms, arm_input.LOCAL6D))


def test_non_finite_arms_are_still_rejected():
    arms = np.zeros((4, 6, 3))
    arms[2, 3, 1] = np.nan
    for name in arm_input.names():
        with pytest.raises(ValueError, match=r"aa: 1 non-finite value\(s\)"):
            arm_input.arms_to_input(arms, name)


@pytest.mark.parametrize("scale", [0.0, 1e-5, 0.5, 3.0])
def test_input_from_quaternions_is_the_axis_angle_input(scale):
    # the streaming node's window arrives as unit quaternions: the same input to float32 rounding
    from b2h_robot.skeleton.rotations import aa_to_quat

    rng = np.random.default_rng(12)
    arms = rng.normal(0, scale, (32, 6, 3))
    for name in (arm_input.BONEDIRS, arm_input.LOCAL6D):
        got = arm_input.finite_arm_quats_to_input(aa_to_quat(arms), name)
        want = arm_input.finite_arms_to_input(arms, name)
        assert got.dtype == np.float32 and got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=0, atol=2e-7)
