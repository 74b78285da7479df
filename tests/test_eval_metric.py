"""Evaluation: the Procrustes keypoint metric, the two baselines and the eval command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from b2h_robot.cli.main import main
from b2h_robot.evaluate.baselines import MedianHandPose, NearestNeighbourSegments
from b2h_robot.evaluate.dataset import NamedClip, resample_clip
from b2h_robot.evaluate.metric import keypoint_error_mm, procrustes_align
from b2h_robot.evaluate.report import evaluate
from b2h_robot.formats.clip import Clip, save_clip
from b2h_robot.skeleton.anatomy import named_shape
from b2h_robot.skeleton.rotations import aa_to_matrix


def smooth_clip(seed: int, n: int = 160, speaker: str = "a") -> Clip:
    rng = np.random.default_rng(seed)
    arms = np.cumsum(rng.normal(0, 0.03, (n, 6, 3)), axis=0)
    hands = np.cumsum(rng.normal(0, 0.02, (n, 2, 16, 3)), axis=0)
    return Clip(fps=30.0, arms=arms, hands=hands, meta={"speaker": speaker})


def test_procrustes_undoes_a_similarity_transform():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(5, 21, 3))
    r = aa_to_matrix(rng.normal(size=(5, 3)))
    moved = 1.7 * np.einsum("bij,bkj->bki", r, gt) + rng.normal(size=(5, 1, 3))
    np.testing.assert_allclose(procrustes_align(moved, gt), gt, atol=1e-9)
    mirrored = gt * np.array([-1.0, 1.0, 1.0])  # a reflection is not a rotation: must stay misaligned
    assert np.abs(procrustes_align(mirrored, gt) - gt).max() > 1e-3


def test_keypoint_error_zero_for_identical_and_mm_scale_for_a_fist():
    flat = np.stack([named_shape("flat", 0), named_shape("flat", 1)])[None].repeat(3, axis=0)
    fist = np.stack([named_shape("fist", 0), named_shape("fist", 1)])[None].repeat(3, axis=0)
    assert np.all(keypoint_error_mm(flat, flat) < 1e-9)
    e = keypoint_error_mm(fist, flat)
    assert e.shape == (3,) and np.all((e > 10) & (e < 100))  # a fist vs a flat hand: centimetres, in mm
    with pytest.raises(ValueError, match=r"\(T, 2, 16, 3\)"):
        keypoint_error_mm(flat[:, 0], flat[:, 0])


def test_keypoint_error_ignores_a_global_rotation_of_each_hand():
    fist = np.stack([named_shape("fist", 0), named_shape("fist", 1)])[None]
    turned = fist.copy()
    turned[:, :, 0] = [0.0, 0.0, 0.0]
    base = fist.copy()
    base[:, :, 0] = [0.7, -0.3, 0.2]  # a different wrist rotation only
    assert keypoint_error_mm(turned, base)[0] < 1e-6


def test_median_and_nearest_neighbour_baselines():
    clips = [NamedClip(f"c{i}", "a", smooth_clip(i)) for i in range(3)]
    med = MedianHandPose.from_clips(clips)
    out = med(clips[0].clip.arms)
    assert out.shape == (160, 2, 16, 3) and np.all(out == out[0])
    nn = NearestNeighbourSegments(clips, segment_frames=32, stride_frames=8)
    # a query that is a training clip finds itself (segment starts are multiples of the stride)
    got = nn(clips[1].clip.arms)
    np.testing.assert_allclose(got, clips[1].clip.hands, atol=1e-6)
    part = nn(clips[2].clip.arms[8:58])  # not aligned, with a partial last segment
    assert part.shape == (50, 2, 16, 3)
    np.testing.assert_allclose(part, clips[2].clip.hands[8:58], atol=1e-6)


def test_evaluate_reports_per_clip_and_overall():
    clips = [NamedClip(f"c{i}", "ab"[i % 2], smooth_clip(i, n=100 + 20 * i)) for i in range(3)]
    def truth(arms):
        return next(c.clip.hands for c in clips if c.clip.arms is arms)

    rep = evaluate(clips, {"truth": truth, "median": MedianHandPose.from_clips(clips)})
    d = rep.to_dict()
    assert d["truth_mm"] < 1e-9 and d["median_mm"] > 0
    assert d["frames"] == 100 + 120 + 140 and len(d["clips"]) == 3 and set(d["groups"]) == {"a", "b"}
    weighted = sum(c["median_mm"] * c["frames"] for c in d["clips"]) / d["frames"]
    assert d["median_mm"] == pytest.approx(weighted, rel=1e-3)


def test_resample_keeps_duration():
    c = smooth_clip(0, n=120)
    c.fps = 60.0
    r = resample_clip(c, 30.0)
    assert r.fps == 30.0 and r.n_frames == 60
    np.testing.assert_allclose(r.arms[10], c.arms[20], atol=1e-6)


def test_eval_cli_json_and_plot(tmp_path, capsys):
    test_dir, train_dir = tmp_path / "test", tmp_path / "train"
    for i in range(2):
        save_clip(smooth_clip(i, n=130, speaker="held"), test_dir / f"t{i}.npz")
    for i in range(3):
        save_clip(smooth_clip(10 + i, n=200, speaker="tr"), train_dir / f"r{i}.npz")
    rc = main(["eval", "--data", str(test_dir), "--train-data", str(train_dir), "--json", "--plot",
               str(tmp_path / "err.png"), "--label", "unit"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("model_mm", "median_mm", "nn_mm", "frames", "clips"):
        assert key in d
    assert d["frames"] == 260 and len(d["clips"]) == 2 and d["label"] == "unit"
    assert all(np.isfinite([d["model_mm"], d["median_mm"], d["nn_mm"]]))
    assert (tmp_path / "err.png").stat().st_size > 1000
    rc = main(["eval", "--data", str(test_dir), "--lookahead", "off"])
    out = capsys.readouterr().out
    assert rc == 0 and "overall" in out
    # still hands have no high-frequency share: the text says n/a (it printed "None%"); the JSON keeps null
    assert "relaxed: finger speed" in out and "high-freq n/a" in out and "None" not in out
    for bad in ("err.txt", "err"):  # refused before the evaluation, naming --plot (it failed after it, unnamed)
        assert main(["eval", "--data", str(test_dir), "--lookahead", "off", "--plot", str(tmp_path / bad)]) == 2
        err = capsys.readouterr().err
        assert f"--plot {tmp_path / bad}: " in err and "not an image type it can write" in err and ".png" in err
        assert "overall" not in err
