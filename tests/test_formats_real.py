"""The real clips in ../shared/data/real convert into canonical clips that are right, not just readable.

Skipped with a message when ../shared is absent (a user's checkout does not have it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from b2h_robot.cli.main import main as cli_main
from b2h_robot.formats.clip import ClipFormatError, load_clip
from b2h_robot.formats.reader import read_motion
from b2h_robot.skeleton.anatomy import decompose_hand
from b2h_robot.skeleton.body import BODY_POINTS, body_and_hands_fk

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
FILES = {
    "zeggs_067_speech.bvh": ("zeggs", 2065),
    "genea2023_sample1.bvh": ("genea", 759),
    "beat2_wayne_smplx.bvh": ("smplx", 250),
}


def _path(name: str) -> Path:
    p = REAL / name
    if not p.is_file():
        pytest.skip(f"real data not available: {p} is missing (it lives in ../shared/data/real beside the repo)")
    return p


_CACHE: dict[str, object] = {}


def _clip(name: str):
    if name not in _CACHE:
        _CACHE[name] = read_motion(_path(name))
    return _CACHE[name]


@pytest.mark.parametrize("name", sorted(FILES))
def test_real_clip_converts_with_finite_values_and_moving_fingers(name):
    skeleton, frames = FILES[name]
    clip = _clip(name)
    assert clip.meta["original_skeleton"] == skeleton
    assert clip.n_frames == frames
    assert clip.fps == 30.0
    assert clip.hands is not None
    assert np.all(np.isfinite(clip.arms)) and np.all(np.isfinite(clip.hands))
    finger_std_deg = np.degrees(clip.hands[:, :, 1:].std(axis=0))  # per joint and component
    assert finger_std_deg.mean() > 1.0, f"fingers barely move: mean per-channel std {finger_std_deg.mean():.2f} deg"
    # the world frame of every source is found (all three are axis-aligned files)
    axes = clip.meta["source_world_axes"]
    assert axes["left"] == "+X"
    assert axes["up"] == ("+Z" if skeleton == "smplx" else "+Y")


@pytest.mark.parametrize("name", sorted(FILES))
def test_real_clip_arm_angles_are_plausible(name):
    """A seated/standing speaker: elbows below the shoulders, hands in front of the body and below the
    head, on their own side, elbows bent between straight and fully flexed."""
    clip = _clip(name)
    pts, _ = body_and_hands_fk(clip.arms.astype(np.float64), None)
    ix = {n: i for i, n in enumerate(BODY_POINTS)}
    head_y = pts[:, ix["head"], 1]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        sh, el, wr = (pts[:, ix[f"{side}_{b}"]] for b in ("shoulder", "elbow", "wrist"))
        assert np.mean(el[:, 1] < sh[:, 1] + 0.05) > 0.85, f"{side} elbow above the shoulder too often"
        assert np.mean(wr[:, 2] > -0.10) > 0.9, f"{side} hand behind the body too often"
        assert np.mean(wr[:, 1] < head_y) > 0.85, f"{side} hand above the head too often"
        assert np.mean(np.sign(wr[:, 0]) == sign) > 0.9, f"{side} hand on the wrong side of the body"
        u, v = el - sh, wr - el
        cos = np.sum(u * v, axis=1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
        flexion = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        assert flexion.max() < 165.0 and np.median(flexion) > 10.0


@pytest.mark.parametrize("name", sorted(FILES))
def test_real_clip_fingers_curl_toward_the_palm(name):
    """On average a speaker's fingers are somewhat flexed; with a wrong sign or frame they would be
    hyper-extended (negative flexion) or twisted."""
    clip = _clip(name)
    for side in (0, 1):
        flex, spread, _ = decompose_hand(clip.hands[:, side].astype(np.float64), side)
        mean_flex_deg = np.degrees(flex[:, 1:].mean())  # index..pinky, all three joints
        assert 3.0 < mean_flex_deg < 60.0, f"hand {side}: mean finger flexion {mean_flex_deg:.1f} deg"
        assert np.degrees(np.abs(spread[:, 1:, 0]).mean()) < 25.0


def test_convert_cli_on_the_real_clips(tmp_path, capsys):
    paths = [str(_path(n)) for n in sorted(FILES)]
    bad = tmp_path / "broken.bvh"
    bad.write_text(Path(paths[0]).read_text()[:5000])  # truncated inside the hierarchy
    rc = cli_main(["convert", *paths, str(bad), "--out", str(tmp_path / "out")])
    assert rc == 1
    err = capsys.readouterr().err
    assert f"b2h-robot convert: {bad}" in err
    for n in FILES:
        clip = load_clip(tmp_path / "out" / (Path(n).stem + ".npz"))
        assert clip.hands is not None and clip.n_frames == FILES[n][1]
    assert not (tmp_path / "out" / "broken.npz").exists()


def test_keypoint_file_is_refused_with_a_reason():
    p = _path("dexretargeting_human_hand_right_keypoints.npy")
    with pytest.raises(ClipFormatError, match="keypoints"):
        read_motion(p)
