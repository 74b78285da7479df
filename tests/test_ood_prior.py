"""The out-of-distribution prior: statistics, runtime easing, the node's smoothing, the switch, old models."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from b2h_robot.model import HandGenerator
from b2h_robot.model import metadata as md
from b2h_robot.model.ood import EASED_THRESHOLD, OodStats, ease_hands, fit_ood_stats, window_features
from b2h_robot.node.stream import StreamConfig, StreamingInference, rest_hands
from b2h_robot.skeleton.anatomy import relaxed_hands
from b2h_robot.skeleton.rotations import aa_to_matrix, aa_to_quat, quat_to_aa
from b2h_robot.sources.base import ArmFrame

FPS = 30.0


def _angle_deg(a_aa: np.ndarray, b_aa: np.ndarray) -> np.ndarray:
    qa, qb = aa_to_quat(a_aa), aa_to_quat(b_aa)
    return np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(qa * qb, -1)), 0, 1)))


def training_like_arms(seed: int, n: int) -> np.ndarray:
    """Smooth arm motion of the tiny model's training distribution (tests/test_train_loop.learnable_clip)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS
    arms = np.zeros((n, 6, 3))
    for j in range(6):
        for a in range(3):
            f, ph = rng.uniform(0.2, 1.0), rng.uniform(0, 2 * np.pi)
            arms[:, j, a] = 0.4 * np.sin(2 * np.pi * f * t + ph)
    return arms


def absurd_arms(seed: int, n: int) -> np.ndarray:
    """Arms far outside that distribution: large rotations flailing by up to 40 degrees per frame."""
    rng = np.random.default_rng(seed)
    return np.array([2.2, -1.8, 1.5]) + rng.uniform(-0.7, 0.7, (n, 6, 3))


@pytest.fixture(scope="module")
def ood_model(tmp_path_factory):
    """A tiny model trained for two epochs and exported the normal way (trainer -> checkpoint -> ONNX)."""
    pytest.importorskip("torch", reason="training a tiny model needs the train extra (torch)")
    from b2h_robot.evaluate.dataset import NamedClip, split_clips
    from b2h_robot.formats.clip import Clip
    from b2h_robot.train.export import export_checkpoint
    from b2h_robot.train.nets import GeneratorConfig
    from b2h_robot.train.trainer import TrainConfig, Trainer

    clips = []
    for i in range(10):
        arms = training_like_arms(i, 640)
        hands = np.zeros((640, 2, 16, 3))
        for side in (0, 1):
            curl = 0.6 * (1 + np.tanh(3 * arms[:, 4 + side, 1]))
            hands[:, side, 1:, 2] = curl[:, None] * (1 if side == 0 else -1)
        spk = "ab"[i % 2]
        clips.append(NamedClip(f"c{i}", spk, Clip(fps=FPS, arms=arms, hands=hands, meta={"speaker": spk})))
    split = split_clips(clips, val_fraction=0.3, seed=0)
    out = tmp_path_factory.mktemp("ood")
    cfg = TrainConfig(epochs=2, batch_size=16, lr=1e-3, threads=1, seed=0, adv_every=0,
                      generator=GeneratorConfig(size=16, dropout=0.0))  # fmt: skip
    tr = Trainer(cfg, split, out)
    tr.fit()
    path = export_checkpoint(out / "best.pt", out / "tiny.onnx")
    return HandGenerator(path)


# -- statistics ------------------------------------------------------------------------------------


def test_statistics_are_generic_over_the_channel_count_and_round_trip():
    rng = np.random.default_rng(0)
    for c in (7, 50):
        mean_x, std_x = rng.normal(0, 1, c), rng.uniform(0.5, 2.0, c)
        z = np.cumsum(rng.normal(0, 0.1, (400, 32, c)), axis=1) + rng.normal(0, 1, (400, 1, c))
        st = fit_ood_stats(z[:300], mean_x, std_x, z_calibration=z[300:], calibration="test split")
        assert st.channels == c and st.whiten.shape == (2 * c, 2 * c)
        assert window_features(z[:3]).shape == (3, 2 * c)
        back = OodStats.from_dict(json.loads(json.dumps(st.to_dict())))
        x = z[300:310] * std_x + mean_x
        np.testing.assert_allclose(back.distance(x), st.distance(x), rtol=1e-4)
        # held-out windows of the same distribution: median distance about 1, the 99th percentile starts easing
        d = st.distance(z[300:] * std_x + mean_x)
        assert 0.5 < np.median(d) < 1.6, np.median(d)
        assert st.d_start == pytest.approx(np.quantile(d, 0.99)) and st.d_full == pytest.approx(2 * st.d_start)
        assert np.mean(st.unfamiliarity(z[300:] * std_x + mean_x) > 0) <= 0.02
        with pytest.raises(ValueError, match=rf"\(B, T, {c}\)"):
            st.distance(np.zeros((1, 32, c + 1)))


def test_unchecked_window_unfamiliarity_is_the_public_one():
    rng = np.random.default_rng(5)
    c = 12
    mean_x, std_x = rng.normal(0, 1, c), rng.uniform(0.5, 2.0, c)
    z = np.cumsum(rng.normal(0, 0.1, (300, 32, c)), axis=1) + rng.normal(0, 1, (300, 1, c))
    st = fit_ood_stats(z[:200], mean_x, std_x, z_calibration=z[200:])
    familiar = z[200:230] * std_x + mean_x
    far = familiar + rng.normal(0, 3.0, familiar.shape)  # up to far outside: u from 0 through (0, 1) to 1
    still = np.broadcast_to(familiar[:, :1], familiar.shape)  # no motion: the speed floor
    seen = set()
    for x in np.concatenate([familiar, far, still, familiar * 1.5]):
        for xx in (x, x.astype(np.float32), x[6:]):  # float64, the network's float32, a warming-up window's tail
            want = float(st.unfamiliarity(xx[None])[0])
            got = st.finite_window_unfamiliarity(xx)
            assert isinstance(got, float) and abs(got - want) <= 1e-12, (got, want)
            seen.add(0 if want == 0 else 2 if want == 1 else 1)
    assert seen == {0, 1, 2}


def test_bad_statistics_name_the_field():
    rng = np.random.default_rng(1)
    st = fit_ood_stats(rng.normal(0, 1, (50, 16, 3)), np.zeros(3), np.ones(3))
    good = st.to_dict()
    for field, value, match in (("format", "x", "'format'"), ("std_x", [1.0, -1.0, 1.0], "'std_x'"),
                                ("feat_mean", [0.0], "'feat_mean'"), ("d_full", 0.0, "d_start < d_full")):  # fmt: skip
        bad = dict(good, **{field: value})
        with pytest.raises(ValueError, match=match):
            OodStats.from_dict(bad, "m.onnx")


def test_ease_hands_is_a_slerp_not_a_linear_mix_of_axis_angles():
    rng = np.random.default_rng(2)
    hands = rng.normal(0, 1.0, (5, 2, 16, 3))
    rest = relaxed_hands()
    half = ease_hands(hands, rest, np.full(5, 0.5))
    # halfway in rotation space: equal angles to both ends, half the total
    a, b, total = _angle_deg(half, hands), _angle_deg(half, np.broadcast_to(rest, hands.shape)), _angle_deg(
        hands, np.broadcast_to(rest, hands.shape))  # fmt: skip
    np.testing.assert_allclose(a, total / 2, atol=1e-6)
    np.testing.assert_allclose(b, total / 2, atol=1e-6)
    lin = 0.5 * (hands + rest)
    assert np.max(np.abs(aa_to_matrix(lin) - aa_to_matrix(half))) > 0.05  # the naive mix is elsewhere
    np.testing.assert_allclose(_angle_deg(ease_hands(hands, rest, 1.0), np.broadcast_to(rest, hands.shape)), 0,
                               atol=1e-5)  # fmt: skip
    np.testing.assert_allclose(ease_hands(hands, rest, 0.0), quat_to_aa(aa_to_quat(hands)), atol=1e-9)
    with pytest.raises(ValueError, match="weight"):
        ease_hands(hands, rest, np.full(4, 0.5))


# -- the runtime -----------------------------------------------------------------------------------


def test_exported_model_carries_statistics_fitted_on_its_training_windows(ood_model):
    st = ood_model.ood
    assert st is not None and ood_model.ood_status.startswith("on")
    assert st.channels == ood_model.in_dim and st.calibration == "validation split" and st.n_fit > 50
    assert md.KEY_OOD in ood_model.metadata


def test_training_like_input_is_familiar_and_absurd_input_is_eased_to_the_relaxed_pose(ood_model):
    g = ood_model
    arms = training_like_arms(100, 600)  # a new clip of the training distribution (seed not trained on)
    u = g.frame_unfamiliarity(arms)
    assert u.shape == (600,) and np.mean(u) < 0.05 and np.mean(u > EASED_THRESHOLD) < 0.1, (np.mean(u),)
    x = np.stack([g.network_input(arms)[s : s + 64] for s in range(0, 536, 32)])
    d_familiar = g.ood.distance(x)
    assert np.median(d_familiar) < g.ood.d_start  # (above 1 here: 133 windows fit 72 features loosely)
    np.testing.assert_allclose(g.predict_long(arms), g.predict_long(arms, ood_prior=False), atol=0.05)

    bad = absurd_arms(0, 300)
    xb = np.stack([g.network_input(bad)[s : s + 64] for s in range(0, 236, 32)])
    assert np.min(g.ood.distance(xb)) > max(2 * g.ood.d_start, 3 * np.max(d_familiar))  # fully eased
    assert np.all(g.frame_unfamiliarity(bad) == 1.0)
    out = g.predict_long(bad)
    raw = g.predict_long(bad, ood_prior=False)
    assert np.max(_angle_deg(out, np.broadcast_to(relaxed_hands(), out.shape))) < 1e-3
    assert np.max(_angle_deg(raw, np.broadcast_to(relaxed_hands(), raw.shape))) > 5.0  # the model's own hands
    hands, uw = g.predict_frames_ood(bad[:64], slice(56, 64))
    assert uw == 1.0
    np.testing.assert_array_equal(hands, g.predict_frames(bad[:64], slice(56, 64)))  # the model's own hands


def test_half_familiar_clip_eases_only_where_it_is_unfamiliar_and_without_jumps(ood_model):
    g = ood_model
    arms = np.concatenate([training_like_arms(101, 300), absurd_arms(1, 300)])
    u = g.frame_unfamiliarity(arms)
    assert np.mean(u[:200]) < 0.05 and np.all(u[350:] > 0.99)
    assert np.max(np.abs(np.diff(u))) < 0.1  # Hann-blended per frame: no step


def _without_ood(src, dst):
    """A copy of a model file without ``b2h.ood``: what a model exported before the statistics looks like."""
    import onnx

    proto = onnx.load(str(src))
    keep = [p for p in proto.metadata_props if p.key != md.KEY_OOD]
    del proto.metadata_props[:]
    proto.metadata_props.extend(keep)
    onnx.save(proto, str(dst))
    return dst


def test_an_old_model_runs_with_the_prior_off_and_says_so_once(monkeypatch, tmp_path):
    from b2h_robot.model import ood

    assert HandGenerator().ood is not None  # the shipped model carries its statistics
    records: list[logging.LogRecord] = []

    class _Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    # the prior's own logger, fresh: earlier tests and libraries may have reconfigured the shared one
    handler = _Keep()
    logger = logging.Logger(ood.LOGGER_NAME, logging.WARNING)
    logger.addHandler(handler)
    monkeypatch.setattr(ood, "_log", logger)
    monkeypatch.setattr(ood, "_warned", set())
    g = HandGenerator(_without_ood(HandGenerator().path, tmp_path / "old.onnx"))
    assert g.ood is None and g.ood_status.startswith("off")
    arms = training_like_arms(3, 100)
    a = g.predict_long(arms)
    b = g.predict_long(arms)
    s = StreamingInference(g, StreamConfig())
    StreamingInference(g, StreamConfig())
    np.testing.assert_array_equal(a, g.predict_long(arms, ood_prior=False))
    np.testing.assert_array_equal(a, b)
    assert len(records) == 1 and records[0].fields == {"model": str(g.path), "reason": g.ood_status}
    assert records[0].getMessage() in ("ood_prior_off", f"{g.path}: out-of-distribution prior off ({g.ood_status})")
    assert g.frame_unfamiliarity(arms) is None and not s.ood_on
    assert s.ood_summary()["enabled"] is False and "no b2h.ood" in s.ood_summary()["status"]
    # switched off on purpose: nothing to say
    records.clear()
    monkeypatch.setattr(ood, "_warned", set())
    g.predict_long(arms, ood_prior=False)
    StreamingInference(g, StreamConfig(ood_prior=False))
    assert records == []


# -- the node --------------------------------------------------------------------------------------


def _stream_run(gen, arms: np.ndarray, cfg: StreamConfig, rate_hz: float = 60.0):
    s = StreamingInference(gen, cfg, rate_hz=rate_hz)
    outs = []
    j = 0
    for k in range(int(len(arms) / FPS * rate_hz)):
        now = k / rate_hz
        while j < len(arms) and j / FPS <= now + 1e-9:
            s.push(ArmFrame(t_s=j / FPS, arms_aa=arms[j], t_arrival_s=j / FPS))
            j += 1
        outs.append(s.step(now))
    return s, outs


def test_node_eases_smoothly_toward_rest_when_the_input_turns_unfamiliar_and_the_switch_turns_it_off(ood_model):
    arms = np.concatenate([training_like_arms(102, 150), absurd_arms(2, 150)])  # 5 s familiar, 5 s absurd
    cfg = StreamConfig(lookahead_frames=4)
    s, outs = _stream_run(ood_model, arms, cfg)
    u = np.array([o.unfamiliarity for o in outs])
    t_switch = 150 / FPS
    ticks = np.arange(len(outs)) / 60.0
    assert u[0] == 1.0  # unsure before the first judged window: at rest
    first = np.flatnonzero(u < 1.0)[0] / 60.0
    assert 0.9 < first < 1.3  # judged once half a window (32 frames, 1.07 s) of input is in
    assert np.all(u[(ticks > 3.5) & (ticks < t_switch)] < 0.05)  # familiar: (almost) no easing
    assert u[-1] > 0.98  # unfamiliar for seconds: at rest
    # smooth: a first-order filter with time constant ood_smooth_s, never more than dt / tau per tick
    assert np.max(np.abs(np.diff(u))) <= (1 / 60.0) / cfg.ood_smooth_s + 1e-9
    late = (ticks > t_switch + 0.1) & (ticks < t_switch + 0.3)
    assert np.all((u[late] > 0.0) & (u[late] < 0.9))  # it takes time: no jump to rest
    rest = rest_hands("relaxed")
    assert np.max(_angle_deg(outs[-1].hands_aa, rest)) < 3.0
    summary = s.ood_summary()
    assert summary["enabled"] and summary["easing"] and summary["eased_ticks"] > 100
    assert summary["max"] == pytest.approx(u.max(), abs=1e-4)

    s_off, outs_off = _stream_run(ood_model, arms, StreamConfig(lookahead_frames=4, ood_prior=False))
    assert not s_off.ood_on and all(o.unfamiliarity == 0.0 for o in outs_off)
    assert np.max(_angle_deg(outs_off[-1].hands_aa, rest)) > 5.0  # the model's own hands, not rest
    assert s_off.ood_summary()["status"].startswith("off: switched off")


def test_background_worker_reports_the_unfamiliarity_too(ood_model):
    arms = absurd_arms(3, 120)
    s = StreamingInference(ood_model, StreamConfig(lookahead_frames=4))
    s.start_worker()
    try:
        import time

        for j in range(len(arms)):
            s.push(ArmFrame(t_s=j / FPS, arms_aa=arms[j], t_arrival_s=j / FPS))
            s.tick(j / FPS)
            s.infer_if_due()
            time.sleep(0.002)
        deadline = time.monotonic() + 2.0
        while s._worker.busy and time.monotonic() < deadline:
            time.sleep(0.005)
        s.tick(len(arms) / FPS)
    finally:
        s.stop_worker()
    assert s.ood_summary()["window_unfamiliarity"] == 1.0 and s.ood_summary()["unfamiliarity"] > 0.5


def test_planned_mode_reports_the_prior_it_applied(ood_model):
    """Planned mode eases with predict_long's prior; --metrics-out's ood object says so (it was {} before)."""
    from b2h_robot.node.loop import PlannedDriver
    from b2h_robot.node.planned import PlannedMotion

    arms = np.concatenate([training_like_arms(4, 150), absurd_arms(5, 150)])
    summaries = {}
    for on in (True, False):
        drv = PlannedDriver(PlannedMotion.from_generator(arms, FPS, ood_model, ood_prior=on))
        us = [drv.tick(i / 60.0).unfamiliarity for i in range(600)]
        summaries[on] = (drv.ood_summary(), np.array(us))
    s, u = summaries[True]
    assert s["enabled"] and s["status"].startswith("on") and s["live_ticks"] == 600
    assert s["eased_ticks"] == int(np.sum(u > EASED_THRESHOLD)) > 200  # the absurd half is eased
    assert s["mean"] == pytest.approx(u.mean(), abs=1e-4) and s["max"] == pytest.approx(u.max(), abs=1e-4)
    s_off, u_off = summaries[False]
    assert not s_off["enabled"] and s_off["status"].startswith("off: switched off") and s_off["eased_ticks"] == 0
    assert np.all(u_off == 0.0)


def test_config_key_and_cli_flag_switch_the_prior():
    import argparse

    from b2h_robot.cli.run import _apply_overrides
    from b2h_robot.common.validate import ConfigError
    from b2h_robot.node.config import parse_config

    base = {"source": {"uri": "replay:x.npz"}}
    assert parse_config(base).stream.ood_prior is True
    cfg = parse_config(base | {"stream": {"ood_prior": False, "ood_smooth_s": 1.5}})
    assert cfg.stream.ood_prior is False and cfg.stream.ood_smooth_s == 1.5
    with pytest.raises(ConfigError, match="stream.ood_prior"):
        parse_config(base | {"stream": {"ood_prior": "no"}})
    with pytest.raises(ConfigError, match="ood_smooth_s"):
        parse_config(base | {"stream": {"ood_smooth_s": 0}})
    args = argparse.Namespace(source=None, sink=None, mode=None, model=None, duration=None, rate=None,
                              lookahead=None, log_format=None, log_level=None, ood_prior="off")  # fmt: skip
    assert _apply_overrides(parse_config(base), args).stream.ood_prior is False
    args.ood_prior = "on"
    assert _apply_overrides(cfg, args).stream.ood_prior is True


def test_node_metrics_and_recording_report_the_prior_per_tick(ood_model, tmp_path):
    from b2h_robot.formats.clip import Clip, load_clip, save_clip
    from b2h_robot.node.loop import LoopConfig, Node, StreamDriver
    from b2h_robot.sinks.record import RecordSink
    from b2h_robot.sources.registry import make_source

    arms = np.concatenate([training_like_arms(104, 150), absurd_arms(4, 120)])
    save_clip(Clip(fps=FPS, arms=arms, hands=None, meta={}), tmp_path / "in.npz")
    stream = StreamingInference(ood_model, StreamConfig(lookahead_frames=4), rate_hz=60.0)
    rec = RecordSink(tmp_path / "out.npz")
    node = Node(StreamDriver(make_source(f"replay:{tmp_path / 'in.npz'}?speed=0"), stream), [rec],
                LoopConfig(rate_hz=60.0))  # fmt: skip
    m = node.run()
    assert m["ood"]["enabled"] and m["ood"]["easing"] and m["ood"]["eased_ticks"] > 60
    u = load_clip(tmp_path / "out.npz").extra["unfamiliarity"]
    assert u.shape == (m["frames_out"],) and u[0] == 1.0 and u[-1] > 0.95 and np.all(u[210:300] < 0.05)


def test_export_fits_statistics_for_an_old_model_from_its_training_clips(tmp_path, capsys):
    pytest.importorskip("torch", reason="b2h-robot export needs the train extra")

    from b2h_robot.cli.main import main
    from b2h_robot.formats.clip import Clip, save_clip

    for i in range(10):
        arms = training_like_arms(200 + i, 300)
        save_clip(Clip(fps=FPS, arms=arms, hands=np.zeros((300, 2, 16, 3)), meta={"speaker": "s"}),
                  tmp_path / "train" / f"c{i}.npz")  # fmt: skip
    old = _without_ood(HandGenerator().path, tmp_path / "old.onnx")
    assert HandGenerator(old).ood is None
    assert main(["export", str(old), "--ood-data", str(tmp_path / "train"), "--out", str(tmp_path / "new.onnx")]) == 0
    assert "note: b2h.ood fitted on only 64 windows of 64 frames (16 to calibrate" in capsys.readouterr().err
    g = HandGenerator(tmp_path / "new.onnx")
    assert HandGenerator(old).ood is None  # --out leaves the source alone
    assert g.ood is not None and g.ood.channels == g.in_dim and "every fifth" in g.ood.calibration
    assert g.ood.n_fit == 8 * 8 and g.ood.n_calibration == 2 * 8  # 8 windows per 300-frame clip (hop 32)
    # weights untouched: the raw model output is the old model's
    arms = training_like_arms(300, 128)
    np.testing.assert_array_equal(g.predict_long(arms, ood_prior=False), HandGenerator(old).predict_long(arms))
    assert np.all(g.frame_unfamiliarity(absurd_arms(5, 128)) == 1.0)


def test_eval_json_reports_the_prior_per_clip_and_with_against_without(ood_model, tmp_path, capsys):
    from b2h_robot.cli.main import main
    from b2h_robot.formats.clip import Clip, save_clip

    hands = np.zeros((300, 2, 16, 3))
    save_clip(Clip(fps=FPS, arms=training_like_arms(105, 300), hands=hands, meta={"speaker": "f"}), tmp_path / "a.npz")
    save_clip(Clip(fps=FPS, arms=absurd_arms(6, 300), hands=hands, meta={"speaker": "u"}), tmp_path / "b.npz")
    assert main(["eval", "--model", str(ood_model.path), "--data", str(tmp_path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["ood_prior"].startswith("on")
    for key in ("model_mm", "model_raw_mm", "stream_L4_mm", "stream_L4_raw_mm", "relaxed_mm", "flat_mm"):
        assert key in d
    fam, unf = d["clips"]
    assert fam["ood"]["model"]["mean"] < 0.05 and fam["ood"]["model"]["eased_share"] < 0.1
    assert unf["ood"]["model"] == {"mean": 1.0, "eased_share": 1.0, "max": 1.0, "frames": 300}
    assert unf["ood"]["stream_L4"]["eased_share"] > 0.8  # the stream needs its warm-up and the filter's rise
    assert unf["model_mm"] == pytest.approx(unf["relaxed_mm"], abs=1e-3)  # fully eased: the relaxed hand
    assert unf["model_raw_mm"] != pytest.approx(unf["model_mm"], abs=0.1)
    assert fam["model_mm"] == pytest.approx(fam["model_raw_mm"], rel=0.05)
    assert d["ood"]["model"]["frames"] == 600 and "model_raw" not in d["ood"]
    t = d["targets"]
    assert t["planned_without_prior_vs_median_ratio"] == d["model_raw_vs_median_ratio"]
    assert t["streaming_without_prior_vs_median_ratio"] == d["stream_L4_raw_vs_median_ratio"]
