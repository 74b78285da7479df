"""SMPL-X / SMPL+H ``.npz``: the canonical convention is SMPL-X's, so rotations come through exactly."""

from __future__ import annotations

import numpy as np
import pytest

from b2h_robot.cli.main import main as cli_main
from b2h_robot.formats.clip import Clip, ClipFormatError, load_clip, save_clip
from b2h_robot.formats.reader import read_motion


def _poses(t: int, joints: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, size=(t, joints * 3)).astype(np.float32)


def test_smplx_npz_gives_exactly_its_own_arm_and_hand_rotations(tmp_path):
    poses = _poses(20, 55)
    p = tmp_path / "beat2_like.npz"
    np.savez(p, poses=poses, mocap_frame_rate=np.array(30), betas=np.zeros(300), gender="neutral")
    clip = read_motion(p)
    P = poses.reshape(20, 55, 3)
    np.testing.assert_array_equal(clip.arms, P[:, [13, 14, 16, 17, 18, 19]])
    np.testing.assert_array_equal(clip.hands[:, 0, 0], P[:, 20])  # left wrist
    np.testing.assert_array_equal(clip.hands[:, 1, 0], P[:, 21])  # right wrist
    np.testing.assert_array_equal(clip.hands[:, 0, 1:], P[:, 25:40])
    np.testing.assert_array_equal(clip.hands[:, 1, 1:], P[:, 40:55])
    assert clip.fps == 30.0
    assert clip.meta["original_skeleton"] == "smplx"


def test_smplh_npz_and_the_other_framerate_key(tmp_path):
    poses = _poses(7, 52, seed=1)
    p = tmp_path / "amass_like.npz"
    np.savez(p, poses=poses, mocap_framerate=np.array(120.0), trans=np.zeros((7, 3)))
    clip = read_motion(p)
    P = poses.reshape(7, 52, 3)
    np.testing.assert_array_equal(clip.arms, P[:, [13, 14, 16, 17, 18, 19]])
    np.testing.assert_array_equal(clip.hands[:, 0, 1:], P[:, 22:37])
    np.testing.assert_array_equal(clip.hands[:, 1, 1:], P[:, 37:52])
    assert clip.fps == 120.0
    assert clip.meta["original_skeleton"] == "smplh"


def test_split_pose_keys_and_3d_poses(tmp_path):
    poses = _poses(5, 52, seed=2).reshape(5, 52, 3)
    p = tmp_path / "split.npz"
    np.savez(p, root_orient=poses[:, 0], pose_body=poses[:, 1:22].reshape(5, 63),
             pose_hand=poses[:, 22:].reshape(5, 90), mocap_frame_rate=60)
    clip = read_motion(p)
    np.testing.assert_allclose(clip.arms, poses[:, [13, 14, 16, 17, 18, 19]])
    q = tmp_path / "three_d.npz"
    np.savez(q, poses=_poses(4, 55).reshape(4, 55, 3), mocap_frame_rate=30)
    assert read_motion(q).n_frames == 4


@pytest.mark.parametrize(
    ("arrays", "match"),
    [
        ({"poses": np.zeros((3, 165))}, "mocap_framerate"),
        ({"mocap_frame_rate": 30, "betas": np.zeros(10)}, "'poses'"),
        ({"poses": np.zeros((3, 100)), "mocap_frame_rate": 30}, "shape"),
        ({"poses": np.full((3, 165), np.nan), "mocap_frame_rate": 30}, "non-finite"),
        ({"poses": np.zeros((3, 165)), "mocap_frame_rate": -1},
         "mocap_frame_rate' must be a plausible frame rate, 1 to 1000 fps, got -1"),
    ],
)
def test_bad_smpl_files_name_the_file_and_key(tmp_path, arrays, match):
    p = tmp_path / "bad.npz"
    np.savez(p, **arrays)
    with pytest.raises(ClipFormatError) as e:
        read_motion(p)
    assert str(p) in str(e.value) and match in str(e.value)


def test_clip_npz_passes_through(tmp_path):
    clip = Clip(fps=30.0, arms=np.zeros((4, 6, 3)), hands=np.zeros((4, 2, 16, 3)), meta={"source": "x"})
    p = save_clip(clip, tmp_path / "c.npz")
    back = read_motion(p)
    assert back.meta["source"] == "x" and back.n_frames == 4


def test_unknown_npz_and_suffix(tmp_path):
    p = tmp_path / "other.npz"
    np.savez(p, foo=np.zeros(3))
    with pytest.raises(ClipFormatError, match="neither a clip"):
        read_motion(p)
    q = tmp_path / "x.fbx"
    q.write_text("x")
    with pytest.raises(ClipFormatError, match="unsupported file type"):
        read_motion(q)
    with pytest.raises(ClipFormatError, match="file not found"):
        read_motion(tmp_path / "missing.bvh")
    r = tmp_path / "broken.npz"
    r.write_bytes(b"not a zip")
    with pytest.raises(ClipFormatError, match=r"broken\.npz: not an \.npz archive \(a zip of \.npy arrays\)"):
        read_motion(r)


def test_convert_cli_single_smplx_file(tmp_path, capsys):
    p = tmp_path / "s.npz"
    np.savez(p, poses=_poses(9, 55), mocap_frame_rate=30)
    out = tmp_path / "clip.npz"
    assert cli_main(["convert", str(p), "--out", str(out)]) == 0
    clip = load_clip(out)
    assert clip.n_frames == 9 and clip.hands is not None
    assert "9 frames" in capsys.readouterr().out
