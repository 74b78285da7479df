"""The procedural gesture corpus: format, determinism, anatomy, arm plausibility, couplings, styles."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from b2h_robot.formats.clip import load_clip
from b2h_robot.skeleton.anatomy import decompose_hand
from b2h_robot.skeleton.body import arm_fk, body_and_hands_fk
from b2h_robot.synth import (
    GENERATOR_VERSION,
    GESTURE_KINDS,
    LICENCE_NOTE,
    PHASES,
    SpeakerStyle,
    generate_clip,
    generate_speaker_clips,
    sample_styles,
    write_corpus,
)

STYLES = sample_styles(6, seed=0)
BEAT_ID = 1 + GESTURE_KINDS.index("beat")
STROKE_ID = PHASES.index("stroke")


def _flex_deg(clip) -> np.ndarray:
    """Finger flexion (T, 2, 5, 3) in degrees, recovered from the axis-angle output."""
    return np.degrees(np.stack([decompose_hand(clip.hands[:, s].astype(np.float64), s)[0] for s in (0, 1)], axis=1))


def _spread_deg(clip) -> np.ndarray:
    return np.degrees(np.stack([decompose_hand(clip.hands[:, s].astype(np.float64), s)[1] for s in (0, 1)], axis=1))


@pytest.fixture(scope="module")
def clips() -> list:
    return [generate_clip(s, 90.0, seed=11) for s in STYLES]


def test_clip_format_and_meta():
    c = generate_clip(STYLES[0], 12.0, seed=1)
    assert c.fps == 30.0
    assert c.arms.shape == (360, 6, 3) and c.arms.dtype == np.float32
    assert c.hands is not None and c.hands.shape == (360, 2, 16, 3) and c.hands.dtype == np.float32
    assert c.meta["licence"] == LICENCE_NOTE
    assert c.meta["speaker_id"] == STYLES[0].speaker_id
    assert c.meta["generator_version"] == GENERATOR_VERSION
    assert SpeakerStyle.from_dict(c.meta["style"]) == STYLES[0]
    assert c.extra["phase"].shape == (360,) and set(np.unique(c.extra["phase"])) <= set(range(len(PHASES)))
    json.dumps(c.meta)  # serialisable


def test_deterministic_under_seed_and_seeds_differ():
    a = generate_clip(STYLES[1], 10.0, seed=5)
    b = generate_clip(STYLES[1], 10.0, seed=5)
    c = generate_clip(STYLES[1], 10.0, seed=6)
    np.testing.assert_array_equal(a.arms, b.arms)
    np.testing.assert_array_equal(a.hands, b.hands)
    assert np.abs(a.arms - c.arms).max() > 0.1
    assert np.abs(a.hands - c.hands).max() > 0.1
    assert sample_styles(4, 3) == sample_styles(4, 3)
    assert sample_styles(4, 3) != sample_styles(4, 4)


def test_all_phases_and_kinds_present(clips):
    phases = np.concatenate([c.extra["phase"] for c in clips])
    kinds = np.concatenate([c.extra["gesture_kind"] for c in clips])
    assert set(np.unique(phases)) == set(range(len(PHASES)))
    assert set(np.unique(kinds)) == set(range(len(GESTURE_KINDS) + 1))


def test_finger_angles_anatomical(clips):
    for c in clips:
        flex = _flex_deg(c)
        assert flex[..., :2].min() >= -10.5 and flex[..., :2].max() <= 100.5
        assert flex[..., 2].min() >= -0.5 and flex[..., 2].max() <= 80.5
        spread = _spread_deg(c)[..., 0]  # joint-1 spreads
        assert np.abs(spread[..., 1:]).max() <= 25.5  # fingers: small spreads
        assert np.abs(spread[..., 0]).max() <= 45.5  # thumb in the palm plane
        # fingers actually move (not frozen shapes)
        assert flex[..., 1:, 0].std(axis=0).mean() > 8.0


def test_motion_is_smooth(clips):
    for c in clips:
        pts, _ = arm_fk(c.arms.astype(np.float64))
        v = np.diff(pts[:, [4, 8]], axis=0) * c.fps
        # m/s: brisk gesture, no teleporting wrists (Kinect v2 gesture captures peak at 2.7 to 5 m/s)
        assert np.linalg.norm(v, axis=-1).max() < 3.5
        assert np.all(np.isfinite(c.hands))


def test_arms_plausible_by_fk(clips):
    for c in clips:
        pts, _ = arm_fk(c.arms.astype(np.float64))
        wr = pts[:, [4, 8]]  # (T, 2, 3)
        x, y, z = wr[..., 0], wr[..., 1], wr[..., 2]
        # never behind the back, never above the head, never below the hanging reach
        assert z.min() > -0.02
        assert y.max() < 0.35 and y.min() > -0.45
        # never inside the torso (a box around the trunk below the shoulders)
        inside = (np.abs(x) < 0.13) & (y < 0.12) & (y > -0.5) & (z < 0.10)
        assert not inside.any(), f"{c.meta['speaker']}: wrist inside the torso at {wr[inside][:3]}"
        # nor the forearms or the fingertips (the hands may rest on the belly, in front of it)
        pts_h, kp = body_and_hands_fk(c.arms.astype(np.float64), c.hands.astype(np.float64))
        mid = 0.5 * (pts_h[:, [3, 7]] + pts_h[:, [4, 8]])
        tips = kp[:, :, [4, 8, 12, 16, 20]]
        for q in (mid, tips):
            assert not ((np.abs(q[..., 0]) < 0.12) & (q[..., 1] < 0.12) & (q[..., 1] > -0.4) & (q[..., 2] < 0.06)).any()
        # each wrist stays on its own side unless the hands meet in front
        assert x[:, 0].min() > -0.10 and x[:, 1].max() < 0.10
        # during strokes and holds, the most forward wrist is in front at chest/belly height
        g = np.isin(c.extra["phase"], [2, 3])
        front = np.argmax(z, axis=1)
        zf, yf = z[np.arange(len(z)), front][g], y[np.arange(len(y)), front][g]
        assert np.mean(zf > 0.12) > 0.95
        assert np.mean((yf > -0.35) & (yf < 0.25)) > 0.95


def test_extended_arm_comes_with_pointing_index(clips):
    reach, point = [], []
    for c in clips:
        pts, _ = arm_fk(c.arms.astype(np.float64))
        d = pts[:, [4, 8]] - pts[:, [2, 6]]
        reach.append(np.hypot(d[..., 0], d[..., 2]).ravel())  # horizontal reach of the wrist
        flex = _flex_deg(c)
        others = flex[:, :, 2:, :2].mean(axis=(-1, -2))
        point.append((others - flex[:, :, 1, :2].mean(-1)).ravel())  # index straighter than the rest
    reach, point = np.concatenate(reach), np.concatenate(point)
    assert np.corrcoef(reach, point)[0, 1] > 0.25
    assert np.median(point[reach > 0.42]) > 40.0
    assert np.median(point[reach < 0.30]) < 10.0


def test_low_arms_relaxed_or_clasped_raised_forearms_open(clips):
    low_flex, raised_flex, low_point = [], [], []
    for c in clips:
        pts, _ = arm_fk(c.arms.astype(np.float64))
        flex = _flex_deg(c)
        fingers = flex[:, :, 1:, :2].mean(axis=(-1, -2))  # (T, 2)
        point = flex[:, :, 2:, :2].mean(axis=(-1, -2)) - flex[:, :, 1, :2].mean(-1)
        for s in (0, 1):
            wrist, elbow = pts[:, 4 + 4 * s], pts[:, 3 + 4 * s]
            fore = (wrist - elbow) / np.linalg.norm(wrist - elbow, axis=-1, keepdims=True)
            low = wrist[:, 1] < -0.22
            # raised forearms while gesturing (arms crossed over the chest raise them too, at rest)
            raised = (fore[:, 1] > 0.5) & np.isin(c.extra["phase"], [STROKE_ID, PHASES.index("hold")])
            low_flex.append(fingers[low, s])
            low_point.append(point[low, s])
            raised_flex.append(fingers[raised, s])
    low_flex, raised_flex, low_point = map(np.concatenate, (low_flex, raised_flex, low_point))
    assert len(low_flex) > 1000 and len(raised_flex) > 300
    # low arms: curled, relaxed or clasped fingers, no pointing
    assert 15.0 < np.median(low_flex) < 70.0
    assert np.median(np.abs(low_point)) < 10.0
    # raised forearms: open hands, straighter fingers (gesture shapes stay near the relaxed hand, so
    # the contrast is moderate: 0.6-0.8 of the low-arm flexion over the speakers and seeds tried)
    assert np.median(raised_flex) < 0.85 * np.median(low_flex)


def _stroke_speed_peaks(clip, side: int) -> tuple[np.ndarray, np.ndarray]:
    pts, _ = arm_fk(clip.arms.astype(np.float64))
    sp = np.linalg.norm(np.gradient(pts[:, 4 + 4 * side], axis=0), axis=-1) * clip.fps
    beat_stroke = (clip.extra["gesture_kind"] == BEAT_ID) & (clip.extra["phase"] == STROKE_ID)
    is_peak = (sp[1:-1] > sp[:-2]) & (sp[1:-1] >= sp[2:]) & beat_stroke[1:-1] & (sp[1:-1] > 0.3)
    return np.where(is_peak)[0] + 1, sp


@pytest.mark.parametrize("lag", [-1, 3])
def test_beat_flicks_at_forearm_speed_peaks(lag):
    style = dataclasses.replace(
        STYLES[1], flick_lag_frames=lag, flick_deg=14.0, kind_weights=(1.0, 0.1, 0.1, 0.1, 0.1)
    )
    c = generate_clip(style, 120.0, seed=2)
    flex = _flex_deg(c)
    offsets = []
    for side in (0, 1):
        peaks, _ = _stroke_speed_peaks(c, side)
        mcp = flex[:, side, 1:, 0].mean(-1)
        for p in peaks:
            lo, hi = max(p - 6, 0), min(p + 7, len(mcp))
            w = mcp[lo:hi]
            k = np.arange(len(w))
            w = w - np.polyval(np.polyfit(k, w, 1), k)  # the flick is a bump on a slow shape change
            offsets.append(int(np.argmin(w)) + lo - p)  # fingers most extended
    offsets = np.array(offsets)
    assert len(offsets) > 40
    assert np.median(offsets) == lag
    assert np.mean(np.abs(offsets - lag) <= 2) > 0.8


def _lag_of_max_xcorr(a: np.ndarray, b: np.ndarray, max_lag: int = 10) -> int:
    a = (a - a.mean()) / a.std()
    b = (b - b.mean()) / b.std()
    r = [np.mean(a[: len(a) - k] * b[k:]) if k >= 0 else np.mean(a[-k:] * b[:k]) for k in range(-max_lag, max_lag + 1)]
    return int(np.argmax(r)) - max_lag


def test_hand_shapes_lead_or_lag_the_arm_per_speaker():
    lags = {}
    for lag in (-4, 0, 3):
        style = dataclasses.replace(STYLES[2], hand_lag_frames=lag)
        c = generate_clip(style, 90.0, seed=4)
        arm_speed = np.linalg.norm(np.gradient(c.arms.astype(np.float64), axis=0), axis=(-1, -2))
        hand_speed = np.abs(np.gradient(_flex_deg(c)[..., :2], axis=0)).sum(axis=(1, 2, 3))
        not_beat = c.extra["gesture_kind"] != BEAT_ID
        lags[lag] = _lag_of_max_xcorr(arm_speed * not_beat, hand_speed * not_beat)
    for lag, est in lags.items():
        assert abs(est - lag) <= 1, lags


def test_styles_differ_between_speakers():
    base = STYLES[0]
    fast = dataclasses.replace(base, tempo=1.35, handedness="right", bilateral_prob=0.1, rest_pose="hanging")
    slow = dataclasses.replace(base, tempo=0.75, handedness="right", bilateral_prob=0.1, rest_pose="hanging")
    lefty = dataclasses.replace(base, tempo=1.0, handedness="left", bilateral_prob=0.1, rest_pose="hanging")

    def wrist_speed(c):
        pts, _ = arm_fk(c.arms.astype(np.float64))
        v = np.linalg.norm(np.gradient(pts[:, [4, 8]], axis=0), axis=-1) * c.fps  # (T, 2) m/s
        moving = np.isin(c.extra["phase"], [1, 2, 4])  # preparation, stroke, retraction
        return v.mean(axis=0), v[moving].max(axis=1).mean()

    (v_fast, m_fast), (v_slow, m_slow), (v_left, _) = (
        wrist_speed(generate_clip(s, 90.0, seed=8)) for s in (fast, slow, lefty)
    )
    assert m_fast > 1.3 * m_slow  # faster tempo: faster movements
    assert v_fast[1] > 1.15 * v_fast[0]  # right-handed: the right wrist moves more
    assert v_left[0] > 1.15 * v_left[1]
    # rest poses: hanging arms hold the wrists wide and low, clasped hands meet in front
    rest_x = {}
    for rest in ("hanging", "clasped", "belly"):
        c = generate_clip(dataclasses.replace(base, rest_pose=rest, rest_alternatives=()), 40.0, seed=9)
        pts, _ = arm_fk(c.arms.astype(np.float64))
        at_rest = c.extra["phase"] == 0
        rest_x[rest] = np.median(np.abs(pts[at_rest][:, [4, 8], 0]))
    assert rest_x["hanging"] > 0.17 and rest_x["clasped"] < 0.06 and rest_x["belly"] < 0.08


def test_speaker_clips_and_corpus_layout(tmp_path):
    clips = generate_speaker_clips(STYLES[3], minutes=1.6, seed=0)
    lengths = [c.duration_s for c in clips]
    assert abs(sum(lengths) - 96.0) < 0.1
    assert all(30.0 - 1e-6 <= s <= 60.0 + 1e-6 for s in lengths)
    summary = write_corpus(tmp_path / "c", n_speakers=2, minutes=0.6, seed=3, show_progress=False)
    on_disk = json.loads((tmp_path / "c" / "corpus.json").read_text())
    assert on_disk["n_speakers"] == 2 and on_disk["licence"] == LICENCE_NOTE
    assert summary["total_frames"] == 2 * 36 * 30
    for name, entry in on_disk["speakers"].items():
        for rec in entry["clips"]:
            clip = load_clip(tmp_path / "c" / rec["path"])
            assert rec["path"].startswith(f"{name}/clip_")
            assert clip.meta["speaker"] == name and clip.hands is not None and clip.n_frames == rec["n_frames"]


def test_bad_arguments_name_the_field():
    with pytest.raises(ValueError, match="handedness"):
        SpeakerStyle(speaker_id=0, handedness="ambidextrous")
    with pytest.raises(ValueError, match="seconds"):
        generate_clip(STYLES[0], 0.0, seed=0)
    with pytest.raises(ValueError, match="minutes"):
        generate_speaker_clips(STYLES[0], minutes=-1, seed=0)


def test_cli_synth_writes_the_layout(tmp_path, capsys):
    from b2h_robot.cli.main import main

    out = tmp_path / "corpus"
    rc = main(["synth", "--speakers", "2", "--minutes", "0.5", "--seed", "7", "--out", str(out), "--quiet"])
    assert rc == 0
    summary = json.loads((out / "corpus.json").read_text())
    assert summary["n_speakers"] == 2 and summary["seed"] == 7
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*.npz"))
    assert files == ["speaker_00/clip_000.npz", "speaker_01/clip_000.npz"]
    assert "wrote 2 clips" in capsys.readouterr().err


def test_fast_wrist_positions_match_arm_fk():
    from b2h_robot.synth.poses import arms_and_wrists_aa, wrist_positions_m

    p = np.random.default_rng(0).uniform(-40.0, 100.0, (200, 2, 9))
    pts, _ = arm_fk(arms_and_wrists_aa(p)[0])
    np.testing.assert_allclose(wrist_positions_m(p), pts[:, [4, 8]], atol=1e-9)


def test_gesture_sides_label_follows_the_moving_arm(clips):
    for c in clips:
        pts, _ = arm_fk(c.arms.astype(np.float64))
        speed = np.linalg.norm(np.gradient(pts[:, [4, 8]], axis=0), axis=-1)  # (T, 2)
        sides = c.extra["gesture_sides"]
        assert set(np.unique(sides)) <= {0, 1, 2, 3}
        assert np.all(sides[c.extra["gesture_kind"] == 0] == 0)
        for label, side in ((1, 0), (2, 1)):
            sel = (c.extra["phase"] == STROKE_ID) & (sides == label)
            if sel.sum() > 30:
                assert speed[sel, side].mean() > 2.0 * speed[sel, 1 - side].mean(), c.meta["speaker"]


def test_elbow_and_wrist_within_range_of_motion(clips):
    from b2h_robot.skeleton.rotations import rotation_angle

    for c in clips:
        pts, _ = arm_fk(c.arms.astype(np.float64))
        for s in (0, 1):
            upper = pts[:, 3 + 4 * s] - pts[:, 2 + 4 * s]
            fore = pts[:, 4 + 4 * s] - pts[:, 3 + 4 * s]
            cos = np.sum(upper * fore, axis=-1) / (np.linalg.norm(upper, axis=-1) * np.linalg.norm(fore, axis=-1))
            flexion = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
            assert flexion.max() < 146.0
        wrist_deg = np.degrees(rotation_angle(c.hands[:, :, 0].astype(np.float64)))
        assert wrist_deg.max() < 95.0


# ------------------------------------------------------------------ recorded idle arms (optional)

SHARED = Path(__file__).resolve().parents[2] / "shared"
REACTIDLE = SHARED / "data" / "arms" / "reactidle"


def _pool(share: float = 1.0):
    from b2h_robot.synth.idle import IdlePool

    rng = np.random.default_rng(0)
    pose = rng.normal(0.0, 0.6, (6, 3))  # one fixed, clearly non-procedural arm pose
    return IdlePool(segments=[np.repeat(pose[None], 900, axis=0)], source="test", share=share), pose


def test_idle_pool_splices_recorded_arms_into_rests_only():
    pool, pose = _pool()
    style = dataclasses.replace(STYLES[0], rest_mean_s=3.0)
    plain = generate_clip(style, 60.0, seed=3)
    spliced = generate_clip(style, 60.0, seed=3, idle_pool=pool)
    w = spliced.extra["idle_splice"]
    assert w.dtype == np.float32 and w.shape == (spliced.n_frames,)
    assert (w > 0).sum() > 60, "no rest got a recording"
    assert np.all(spliced.extra["phase"][w > 0] == PHASES.index("rest"))
    # outside the splices the clip is exactly the procedural one
    np.testing.assert_array_equal(spliced.arms[w == 0], plain.arms[w == 0])
    np.testing.assert_array_equal(spliced.hands[w == 0], plain.hands[w == 0])
    # fully spliced frames carry the recording's arms
    full = w == 1.0
    assert full.sum() > 30
    np.testing.assert_allclose(spliced.arms[full], np.broadcast_to(pose, spliced.arms[full].shape), atol=1e-5)
    # the cross-fades start and end without a jump (minimum-jerk weights: zero slope at both ends)
    on = np.r_[0, (w > 0).astype(np.int8), 0]
    edges = np.flatnonzero(np.diff(on))
    step = np.abs(np.diff(spliced.arms.astype(np.float64), axis=0)).max(axis=(1, 2))
    plain_step = np.abs(np.diff(plain.arms.astype(np.float64), axis=0)).max(axis=(1, 2))
    for e in edges:
        k = min(max(e - 1, 0), len(step) - 1)
        assert step[k] <= plain_step[k] + 0.01, (e, step[k], plain_step[k])
    assert spliced.meta["idle_arms"]["source"] == "test"
    assert "recorded idle motion from test" in spliced.meta["licence"] and plain.meta["licence"] == LICENCE_NOTE


def test_idle_pool_share_zero_changes_nothing_and_bad_share_is_named():
    from b2h_robot.synth.idle import IdlePool

    pool, _ = _pool(share=0.0)
    a = generate_clip(STYLES[1], 30.0, seed=1, idle_pool=pool)
    b = generate_clip(STYLES[1], 30.0, seed=1)
    np.testing.assert_array_equal(a.arms, b.arms)
    assert not a.extra["idle_splice"].any()
    with pytest.raises(ValueError, match="share"):
        IdlePool(segments=[np.zeros((10, 6, 3))], source="x", share=1.5)
    with pytest.raises(ValueError, match="no usable idle segments"):
        IdlePool(segments=[], source="empty")


def test_cli_synth_idle_arms_missing_folder(tmp_path, capsys):
    from b2h_robot.cli.main import main

    rc = main(["synth", "--speakers", "1", "--minutes", "0.2", "--out", str(tmp_path / "c"), "--quiet",
               "--idle-arms", str(tmp_path / "nowhere")])
    assert rc == 2
    assert "--idle-arms" in capsys.readouterr().err


@pytest.mark.skipif(not REACTIDLE.is_dir(), reason=f"ReActIdle recordings not found at {REACTIDLE}")
def test_reactidle_reads_as_canonical_idle_arms():
    from b2h_robot.skeleton.rotations import rotation_angle
    from b2h_robot.synth.idle import is_idle_bvh, load_idle_pool, read_idle_bvh

    f = sorted(REACTIDLE.rglob("*.bvh"))[0]
    assert is_idle_bvh(f)
    clip = read_idle_bvh(f)
    assert clip.hands is None and clip.arms.shape[1:] == (6, 3) and clip.fps == 24.0
    pts, _ = arm_fk(clip.arms.astype(np.float64))
    # standing idle: the wrists hang below the shoulders, on their own side, the collars lowered
    assert np.median(pts[:, 4, 1]) < -0.1 and np.median(pts[:, 8, 1]) < -0.1
    assert np.median(pts[:, 4, 0]) > 0.0 > np.median(pts[:, 8, 0])
    assert 10.0 < np.degrees(np.median(rotation_angle(clip.arms[:, :2].astype(np.float64)))) < 35.0
    pool = load_idle_pool(f, share=0.5)
    assert len(pool.segments) == 1 and abs(pool.seconds - clip.duration_s) < 0.2


# ------------------------------------------------------------------ statistics (b2h_robot.synth.stats)


def test_angular_speed_and_resampling_of_a_known_rotation():
    from b2h_robot.synth.stats import angular_speed_deg_s, resample_aa

    fps = 24.0
    t = np.arange(48) / fps
    aa = np.zeros((48, 6, 3))
    aa[:, :, 2] = np.radians(30.0) * t[:, None]  # 30 deg/s about Z, every joint
    np.testing.assert_allclose(angular_speed_deg_s(aa, fps), 30.0, rtol=1e-9)
    up = resample_aa(aa, fps, 30.0)
    assert len(up) == 59
    # slerp upsampling keeps the speed (frame repetition would put zero-speed frames in)
    np.testing.assert_allclose(angular_speed_deg_s(up, 30.0), 30.0, rtol=1e-6)


def test_corpus_statistics_in_the_designed_ranges(clips):
    """The arms use the collar like standing people (ReActIdle: 20.5 deg lowered at rest), rest calmly, and
    the hands stay near relaxed and move slowly (issue 11: as much and as fast as relaxed hands, not more)."""
    from b2h_robot.synth.stats import collect, summarise

    s = summarise(collect("test", clips))
    assert 12.0 < s["collar_angle_mean_deg"] < 28.0
    assert 50.0 < s["shoulder_angle_mean_deg"] < 75.0
    assert s["shoulder_speed_p90_deg_s"] > 60.0 and s["elbow_speed_p90_deg_s"] > 80.0  # real strokes happen
    assert s["finger_speed_p50_deg_s"] < 12.0 and s["finger_speed_mean_deg_s"] < 30.0
    rest_speed = []
    for c in clips:
        from b2h_robot.synth.stats import angular_speed_deg_s

        sp = angular_speed_deg_s(c.arms.astype(np.float64), c.fps)[:, 2:4]
        rest_speed.append(sp[c.extra["phase"][1:] == 0].ravel())
    assert 1.5 < np.median(np.concatenate(rest_speed)) < 8.0  # idle motion: neither frozen nor busy
    # relaxed most of the time: the long fingers' mean MCP+PIP flexion within 12 deg of the speaker's relaxed
    # hand in most frames (the rest are gesture shapes and contact poses: clasped, on the belly, on the hip)
    from b2h_robot.synth.poses import HAND_SHAPES

    near = []
    for c in clips:
        relaxed = HAND_SHAPES["relaxed"][3:15].reshape(4, 3)[:, :2]
        relaxed = (relaxed + c.meta["style"]["finger_tension_deg"] * (relaxed > 3.0)).mean()
        flex = _flex_deg(c)[:, :, 1:, :2].mean(axis=(-1, -2))  # (T, 2)
        near.append(np.abs(flex - relaxed).ravel() < 12.0)
    assert np.mean(np.concatenate(near)) > 0.5


def test_corpus_stats_script_tabulates_a_corpus(tmp_path, capsys):
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "corpus_stats.py"
    spec = importlib.util.spec_from_file_location("corpus_stats", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    write_corpus(tmp_path / "c", n_speakers=2, minutes=0.5, seed=1, show_progress=False)
    out = tmp_path / "s.json"
    assert mod.main(["--set", f"tiny={tmp_path / 'c'}", "--json", str(out)]) == 0
    table = capsys.readouterr().out
    assert table.startswith("| | tiny |") and "collar angle, mean (deg)" in table
    s = json.loads(out.read_text())["tiny"]
    assert s["seconds"] == pytest.approx(60.0, abs=0.5)
    assert 0.0 < s["finger_speed_p50_deg_s"] < s["finger_speed_p90_deg_s"]
    with pytest.raises(SystemExit):
        mod.main(["--set", "no-equals-sign"])


def test_shape_strength_range_randomises_only_that_field():
    from b2h_robot.synth.styles import SHAPE_STRENGTH_RANGE

    default = sample_styles(8, seed=2)
    assert sample_styles(8, seed=2, shape_strength=SHAPE_STRENGTH_RANGE) == default
    wide = sample_styles(8, seed=2, shape_strength=(0.0, 0.1))
    assert all(0.0 <= s.shape_strength <= 0.1 for s in wide)
    assert [dataclasses.replace(s, shape_strength=0.5) for s in wide] == [
        dataclasses.replace(s, shape_strength=0.5) for s in default
    ]
    for bad in ((0.5, 0.2), (-0.1, 0.5), (0.2, 1.5), (0.0, float("nan"))):
        with pytest.raises(ValueError, match="shape_strength"):
            sample_styles(2, seed=0, shape_strength=bad)


def test_zero_shape_strength_keeps_gesture_hands_nearer_relaxed():
    style = STYLES[1]
    spread = {}
    for strength in (0.0, 0.65):
        clip = generate_clip(dataclasses.replace(style, shape_strength=strength), 40.0, seed=1)
        flex = _flex_deg(clip)  # (T, 2, 5, 3) degrees
        spread[strength] = float(np.abs(flex - np.median(flex, axis=0)).mean())
    assert spread[0.0] < 0.8 * spread[0.65], spread


def test_cli_synth_shape_strength(tmp_path, capsys):
    from b2h_robot.cli.main import main

    out = tmp_path / "corpus"
    args = ["synth", "--speakers", "2", "--minutes", "0.5", "--seed", "7", "--out", str(out), "--quiet"]
    assert main(args + ["--shape-strength", "0,0.2"]) == 0
    summary = json.loads((out / "corpus.json").read_text())
    assert summary["shape_strength_range"] == [0.0, 0.2]
    assert all(0.0 <= s["style"]["shape_strength"] <= 0.2 for s in summary["speakers"].values())
    with pytest.raises(SystemExit):
        main(args + ["--shape-strength", "0.7,0.1"])
    assert "0 <= LO <= HI <= 1" in capsys.readouterr().err


def test_lax_share_only_sets_that_field_and_flattens_gesture_hands():
    default = sample_styles(8, seed=2)
    lax = sample_styles(8, seed=2, lax_share=1.0)
    assert all(s.lax_share == 1.0 for s in lax) and all(s.lax_share == 0.0 for s in default)
    assert [dataclasses.replace(s, lax_share=0.0) for s in lax] == default
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="lax_share"):
            sample_styles(2, seed=0, lax_share=bad)
    with pytest.raises(ValueError, match="lax_share"):
        dataclasses.replace(STYLES[0], lax_share=2.0)
    # a lax share of 0 is the library's corpus bit for bit
    style = STYLES[2]
    base = generate_clip(style, 20.0, seed=3)
    np.testing.assert_array_equal(generate_clip(dataclasses.replace(style, lax_share=0.0), 20.0, seed=3).hands,
                                  base.hands)
    # a share of 1: every shape made at the speaker's strength is the lax flat hand (same draws as asking for
    # "flat"), whose long fingers are less curled than the speaker's relaxed hand; a shape given its own strength
    # (pointing, contact poses) stays itself
    from b2h_robot.synth.generator import _Speaker

    lax_style = dataclasses.replace(style, lax_share=1.0)

    def made(st, name, strength=None):
        return _Speaker(st, np.random.default_rng(11)).shape(name, strength=strength)

    for name in ("cup", "claw", "open", "pinch"):
        np.testing.assert_array_equal(made(lax_style, name), made(lax_style, "flat"))
        assert not np.array_equal(made(style, name), made(lax_style, name))
    np.testing.assert_array_equal(made(lax_style, "point", 0.9), made(style, "point", 0.9))
    sp = _Speaker(lax_style, np.random.default_rng(5))
    long_fingers = slice(3, 15)
    lax_hands = np.stack([sp.shape("claw") for _ in range(50)])
    assert lax_hands[:, long_fingers].mean() < sp.relaxed[long_fingers].mean() - 5.0
    claw = np.stack([_Speaker(style, np.random.default_rng(s)).shape("claw") for s in range(50)])
    assert lax_hands[:, long_fingers].mean() < claw[:, long_fingers].mean() - 10.0


def test_cli_synth_lax_share(tmp_path, capsys):
    from b2h_robot.cli.main import main

    out = tmp_path / "corpus"
    args = ["synth", "--speakers", "2", "--minutes", "0.5", "--seed", "7", "--out", str(out), "--quiet"]
    assert main(args + ["--lax-share", "0.5"]) == 0
    summary = json.loads((out / "corpus.json").read_text())
    assert summary["lax_share"] == 0.5
    assert all(s["style"]["lax_share"] == 0.5 for s in summary["speakers"].values())
    with pytest.raises(SystemExit):
        main(args + ["--lax-share", "1.5"])
    assert "expected a number in [0, 1]" in capsys.readouterr().err
