"""Streaming inference with real ONNX models: warm-up, lookahead, resampling, rejects, blending, stall/resume."""

from __future__ import annotations

import numpy as np
import pytest

from b2h_robot.model import HandGenerator
from b2h_robot.node.planned import PlannedMotion
from b2h_robot.node.stream import ArmHistory, StreamConfig, StreamingInference, rest_hands
from b2h_robot.skeleton.rotations import aa_to_quat, quat_to_aa
from b2h_robot.sources.base import ArmFrame

FPS = 30.0


@pytest.fixture(scope="module")
def gen():
    return HandGenerator()


@pytest.fixture(scope="module")
def random_gen(tmp_path_factory):
    """A small real model with random weights (its output depends strongly on the input), exported on the fly."""
    torch = pytest.importorskip("torch", reason="exporting a model on the fly needs the train extra (torch)")
    from b2h_robot.train.export import export_standardised
    from b2h_robot.train.nets import Generator, GeneratorConfig, StandardisedGenerator

    torch.manual_seed(1)
    g = Generator(GeneratorConfig(size=32))
    model = StandardisedGenerator(g, torch.zeros(36), torch.ones(36) * 0.2, torch.zeros(192), torch.ones(192)).eval()
    path = export_standardised(model, tmp_path_factory.mktemp("m") / "rand.onnx", fps=FPS, window_frames=64,
                               training_data={"note": "random weights, test only"})  # fmt: skip
    return HandGenerator(path)


def motion(t: np.ndarray) -> np.ndarray:
    """A smooth arm motion (T, 6, 3) as a function of time in seconds."""
    t = np.asarray(t, dtype=np.float64)[:, None, None]
    base = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, -0.1], [0.2, 0.3, -1.0], [0.2, -0.3, 1.0], [0.0, -1.0, 0.0],
                     [0.0, 1.0, 0.0]])  # fmt: skip
    wob = 0.35 * np.sin(2 * np.pi * 0.7 * t + np.arange(6)[None, :, None] + np.arange(3)[None, None, :])
    return base[None] + wob


def frame(t: float, arms=None, arrival=None) -> ArmFrame:
    a = motion(np.array([t]))[0] if arms is None else arms
    return ArmFrame(t_s=t, arms_aa=a, t_arrival_s=t if arrival is None else arrival)


def max_step_deg(outs) -> float:
    """Largest per-tick change of any hand joint's rotation, degrees."""
    q = np.stack([aa_to_quat(o.hands_aa) for o in outs])
    return float(np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(q[1:] * q[:-1], -1)), 0, 1))).max())


def run_stream(stream, times, tick_times=None):
    outs = []
    ticks = times if tick_times is None else tick_times
    j = 0
    for now in ticks:
        while j < len(times) and times[j] <= now + 1e-9:
            stream.push(frame(times[j]))
            j += 1
        outs.append(stream.step(now))
    return outs


def test_warmup_then_ok_and_lookahead_timing(gen):
    L = 4
    s = StreamingInference(gen, StreamConfig(lookahead_frames=L, ease_s=0.2))
    times = np.arange(100) / FPS
    outs = run_stream(s, times)
    statuses = [o.status for o in outs]
    W = s.W  # the window the stream runs (the shipped model recommends 32 frames for streaming)
    assert W == gen.stream_window_frames
    assert statuses[0] == "warmup" and statuses[W - 2] == "warmup"
    assert statuses[W - 1] != "warmup" and statuses[-1] == "ok"
    for o, t in zip(outs, times, strict=True):
        assert o.t_s == pytest.approx(t - L / FPS)  # the pose for t is emitted when t + L has arrived
        assert np.all(np.isfinite(o.hands_aa)) and o.hands_aa.shape == (2, 16, 3)
    # the arms of a frame are the input at the emitted time (slerp in the history)
    assert np.allclose(outs[50].arms_aa, motion(np.array([times[50] - L / FPS]))[0], atol=1e-6)
    assert s.metrics.counters["frames_in"] == 100


def test_rejects_duplicates_out_of_order_and_non_finite(gen):
    s = StreamingInference(gen, StreamConfig(lookahead_frames=0))
    assert s.push(frame(0.0))
    assert s.push(frame(1 / FPS))
    assert not s.push(frame(1 / FPS))  # duplicate
    assert not s.push(frame(0.5 / FPS, arrival=1.1 / FPS))  # late, out of order
    bad = motion(np.array([2 / FPS]))[0].copy()
    bad[2, 1] = np.nan
    assert not s.push(frame(2 / FPS, arms=bad))
    assert not s.push(frame(2 / FPS, arms=np.zeros((5, 3))))
    assert s.push(frame(2 / FPS))
    c = s.metrics.counters
    assert (c["rejected.duplicate"], c["rejected.out_of_order"], c["rejected.non_finite"], c["rejected.bad_shape"]) == (
        1, 1, 1, 1)  # fmt: skip
    assert c["frames_in"] == 3
    out = s.step(2 / FPS)
    assert np.all(np.isfinite(out.hands_aa)) and np.all(np.isfinite(out.arms_aa))


def test_resampling_any_input_rate_to_model_fps():
    grid = 2.0 + np.arange(64) / FPS  # a window of model frames
    for rate in (24.0, 30.0, 60.0, 100.0, 240.0):
        h = ArmHistory(4096, keep_s=5.0)
        t_in = np.arange(0.0, 5.0, 1.0 / rate)
        for t, q in zip(t_in, aa_to_quat(motion(t_in)), strict=True):
            h.append(t, q)
        got = quat_to_aa(h.resample(grid))
        diff = np.degrees(np.max(np.abs(got - motion(grid))))
        assert diff < (1.0 if rate >= 60 else 3.0), f"{rate} Hz input resampled with {diff:.2f} deg error"
    # before the first sample: the first frame repeated (the warm-up pad); after the last: held
    h = ArmHistory(256, keep_s=5.0)
    h.append(1.0, aa_to_quat(motion(np.array([1.0]))[0]))
    h.append(1.1, aa_to_quat(motion(np.array([1.1]))[0]))
    pad = quat_to_aa(h.resample(np.array([0.0, 0.5, 5.0])))
    assert np.allclose(pad[0], motion(np.array([1.0]))[0], atol=1e-9) and np.allclose(pad[1], pad[0])
    assert np.allclose(pad[2], motion(np.array([1.1]))[0], atol=1e-9)


def test_history_is_bounded():
    h = ArmHistory(128, keep_s=1.0)
    q = aa_to_quat(np.zeros((6, 3)))
    for i in range(10_000):
        h.append(i / 100.0, q)
    assert h.n <= 128 and h.t_last == pytest.approx(99.99)


def _dist_deg(hands_a, hands_b) -> float:
    return max_step_deg([_Out(hands_a), _Out(hands_b)])


class _Out:
    def __init__(self, hands):
        self.hands_aa = hands


def test_stall_eases_to_rest_and_resume_eases_back(gen):
    cfg = StreamConfig(lookahead_frames=2, stall_timeout_s=0.25, ease_s=0.5)
    s = StreamingInference(gen, cfg)
    times = np.arange(90) / FPS  # 3 s of input
    outs = run_stream(s, times)
    assert outs[-1].status == "ok"
    rest = rest_hands("relaxed")
    # input stops: tick on for 1.2 s
    quiet = times[-1] + np.arange(1, 37) / FPS
    stalled = [s.step(now) for now in quiet]
    assert [o.status for o in stalled[:7]] == ["ok"] * 7  # within stall_timeout_s
    assert stalled[10].status == "stalled"
    assert np.allclose(stalled[-1].hands_aa, rest, atol=1e-5)  # after stall_timeout_s + ease_s: at rest
    # while stalled the hands slerp from the frozen live pose to rest: monotone, spread over the ease
    ease = [o for o in stalled if o.status == "stalled"]
    to_rest = [_dist_deg(o.hands_aa, rest) for o in ease]
    assert all(b <= a + 1e-6 for a, b in zip(to_rest, to_rest[1:], strict=False))
    span = to_rest[0]
    assert max_step_deg(ease) < 0.15 * span + 0.1
    assert s.metrics.counters["stalls"] == 1
    # input returns after 1.2 s (a hole > max_gap_s: the history restarts) and the hands ease back:
    # after i ticks they are at most smoothstep(i * dt / ease_s) of the way from rest (any live pose
    # is at most 180 degrees away), so the first ticks stay close to rest instead of switching
    back = run_stream(s, quiet[-1] + np.arange(1, 81) / FPS)
    assert back[0].status == "warmup" and back[-1].status == "ok"
    for i, o in enumerate(back[:15]):
        x = min(1.0, (i + 1) / FPS / cfg.ease_s)
        assert _dist_deg(o.hands_aa, rest) <= x * x * (3 - 2 * x) * 180.0 + 1e-6, i
    assert not np.allclose(back[-1].hands_aa, rest, atol=1e-2)
    assert s.metrics.counters["gaps_reset"] == 1
    assert s.metrics.counters["stalls"] == 1


def _dist_deg(hands_a, hands_b) -> float:
    qa, qb = aa_to_quat(hands_a), aa_to_quat(hands_b)
    return float(np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(qa * qb, -1)), 0, 1))).max())


def test_short_gap_is_bridged_and_clock_jump_resyncs(gen):
    s = StreamingInference(gen, StreamConfig(lookahead_frames=0))
    for t in np.arange(30) / FPS:
        s.push(frame(t))
    assert s.push(frame(1.0 + 0.2))  # a 0.2 s hole: bridged
    assert s.metrics.counters["gaps_bridged"] == 1
    # the sender restarts: its clock goes back to 0 while arrival time goes on
    assert s.push(ArmFrame(t_s=0.0, arms_aa=motion(np.array([0.0]))[0], t_arrival_s=1.25))
    assert s.metrics.counters["clock_resets"] == 1
    assert s.push(ArmFrame(t_s=1 / FPS, arms_aa=motion(np.array([0.0]))[0], t_arrival_s=1.25 + 1 / FPS))
    out = s.step(1.3)
    assert np.all(np.isfinite(out.hands_aa))


def test_blending_never_jumps(random_gen):
    """Consecutive windows of a strongly input-dependent model disagree; the fade keeps the output smooth."""
    times = np.arange(150) / FPS
    ticks = np.arange(300) / 60.0  # ticks at 60 Hz on 30 Hz input
    max_step = {}
    for blend in (1, 6):
        s = StreamingInference(random_gen, StreamConfig(lookahead_frames=0, blend_ticks=blend, ease_s=0.05,
                                                        infer_every_ticks=2))  # fmt: skip
        outs = run_stream(s, times, ticks)
        max_step[blend] = max_step_deg(outs[80:])
    assert max_step[1] > 1.0  # without blending the window switch shows
    assert max_step[6] < 0.6 * max_step[1], max_step


def test_planned_mode_plays_full_context_hands_in_sync(gen):
    arms = motion(np.arange(120) / FPS)
    pm = PlannedMotion.from_generator(arms, FPS, gen)
    ref = gen.predict_long(arms)
    a, h = pm.sample(40 / FPS)
    assert np.allclose(a, arms[40], atol=1e-6) and np.allclose(h, ref[40], atol=1e-5)
    # a 60 fps plan is resampled to the model's 30 fps and keeps its duration
    arms60 = motion(np.arange(240) / 60.0)
    pm60 = PlannedMotion.from_generator(arms60, 60.0, gen)
    assert pm60.fps == FPS and pm60.duration_s == pytest.approx(239 / 60, abs=1 / FPS)
    a, _ = pm60.sample(1.5)
    assert np.allclose(a, motion(np.array([1.5]))[0], atol=2e-3)


def test_auto_inference_cadence_is_one_window_per_model_frame(gen):
    # speculate "auto": on for a generator that runs a batch of windows, and then a fade 1.1 times as long
    for rate, k in ((30.0, 1), (60.0, 2), (90.0, 3), (120.0, 4)):
        s = StreamingInference(gen, StreamConfig(), rate_hz=rate)
        assert (s.cfg.infer_every_ticks, s.cfg.blend_ticks, s.cfg.speculate) == (k, 1.1 * max(2, k), True)
        s = StreamingInference(gen, StreamConfig(speculate=False), rate_hz=rate)
        assert (s.cfg.infer_every_ticks, s.cfg.blend_ticks, s.cfg.speculate) == (k, max(2, k), False)
    s = StreamingInference(gen, StreamConfig(infer_every_ticks=3, blend_ticks=1), rate_hz=60.0)
    assert (s.cfg.infer_every_ticks, s.cfg.blend_ticks, s.cfg.speculate) == (3, 1, False)  # not one model frame
    s = StreamingInference(gen, StreamConfig(infer_every_ticks=4), rate_hz=60.0)
    assert (s.cfg.blend_ticks, s.cfg.speculate) == (4, False)
    times = np.arange(100) / 60.0
    s = StreamingInference(gen, StreamConfig(), rate_hz=60.0)
    run_stream(s, times)
    assert s.metrics.counters["inferences"] == pytest.approx(50, abs=1)


def _full_window_stream(gen, cfg, rate_hz):
    """The pre-optimisation reference: every window converted whole (``predict_frames`` of all 64 = ``predict``)."""
    s = StreamingInference(gen, cfg, rate_hz=rate_hz)
    s.first_frame, s._frames = 0, slice(0, s.W)
    return s


def _events(seed: int):
    """Jittered 30 Hz input with a bridged hole, a history reset, a sender clock restart and a stall."""
    rng = np.random.default_rng(seed)
    ev, t_send, t_arr = [], 0.0, 0.0
    for k in range(330):
        step = 1 / FPS
        if k == 100:
            step = 0.2  # bridged gap
        elif k == 180:
            step = 0.8  # > max_gap_s: the history restarts
        elif k == 250:
            step = 0.35  # a stall (> stall_timeout_s), then resume
        t_arr += step
        t_send = 0.0 if k == 220 else t_send + step  # k == 220: the sender restarts its clock
        ev.append(ArmFrame(t_s=t_send, arms_aa=motion(np.array([t_arr]))[0], t_arrival_s=t_arr + rng.uniform(0, 4e-3)))
    return ev


@pytest.mark.parametrize("lookahead", [0, 4, 20, 63])
def test_partial_window_conversion_matches_full_window_predict(random_gen, lookahead):
    """The node converts only a window's last frames; its output equals the full-window path to 1e-5 rad."""
    W = random_gen.window_frames
    x = motion(np.arange(W) / FPS)
    assert np.allclose(random_gen.predict_frames(x, slice(50, W)), random_gen.predict(x)[50:], atol=1e-6)
    with pytest.raises(ValueError, match="frames"):
        random_gen.predict_frames(x, slice(W, W + 3))
    for rate in (60.0, 30.0):
        cfg = StreamConfig(lookahead_frames=lookahead)
        new, ref = StreamingInference(random_gen, cfg, rate_hz=rate), _full_window_stream(random_gen, cfg, rate)
        assert new.first_frame == max(0, W - 2 - lookahead) and ref.first_frame == 0
        ev, j, worst, live = _events(lookahead), 0, 0.0, 0
        for now in np.arange(0, ev[-1].t_arrival_s + 0.6, 1 / rate):
            while j < len(ev) and ev[j].t_arrival_s <= now:
                assert new.push(ev[j]) == ref.push(ev[j])
                j += 1
            a, b = new.step(now), ref.step(now)
            assert a.status == b.status and a.t_s == b.t_s
            worst = max(worst, float(np.abs(a.hands_aa - b.hands_aa).max()), float(np.abs(a.arms_aa - b.arms_aa).max()))
            live += a.status == "ok"
        assert worst < 1e-5, worst
        assert live > 100 and new.metrics.counters["inferences"] == ref.metrics.counters["inferences"] > 50
        assert new.metrics.counters["gaps_reset"] == 1 and new.metrics.counters["clock_resets"] == 1


def test_worker_stops_promptly_with_a_window_still_queued():
    """A window handed over just before the node stops (queued behind the one running) must not keep the
    worker waiting: stop() returns at once and the thread ends (it used to wait out its 2 s join)."""
    import threading
    import time

    from b2h_robot.node.stream import _InferenceWorker

    running = threading.Event()
    release = threading.Event()

    class SlowGenerator:
        window_frames, fps = 4, 30.0

        def predict_window_quat(self, arms, frames, *, ood_from=None, account=None, quats=False):
            running.set()
            release.wait(5.0)
            return np.tile([0.0, 0.0, 0.0, 1.0], (2, 2, 16, 1)), None

    worker = _InferenceWorker(SlowGenerator(), slice(2, 4))
    arms = np.tile([0.0, 0.0, 0.0, 1.0], (4, 6, 1))
    worker.submit(0.0, arms, 0)
    assert running.wait(5.0)
    worker._jobs.put_nowait((0.1, arms, 1, 0, None))  # the next window, queued while the first still runs
    threading.Timer(0.05, release.set).start()
    t0 = time.monotonic()
    worker.stop()
    assert time.monotonic() - t0 < 1.0
    assert not worker._thread.is_alive()


def test_speculative_pair_extrapolates_each_newest_frame():
    """For arms turning at a constant rate the extrapolated newest frames are the true ones."""
    from b2h_robot.node.stream import speculative_pair

    t = np.arange(10) / FPS
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    aa = (0.2 + 1.1 * t)[:, None, None] * axis[None, None, :] * np.ones((1, 6, 1))  # (T, 6, 3), constant rate
    q = aa_to_quat(aa)
    pair = speculative_pair(q[:9])
    assert pair.shape == (2, 9, 6, 4)
    np.testing.assert_array_equal(pair[0, :-1], q[:8])
    np.testing.assert_array_equal(pair[1, :-1], q[1:9])
    np.testing.assert_allclose(pair[0, -1], q[8], atol=1e-12)
    np.testing.assert_allclose(pair[1, -1], q[9], atol=1e-12)


def test_predict_windows_quat_is_each_window_alone(random_gen):
    g = random_gen
    w = g.window_frames
    rng = np.random.default_rng(3)
    arms = aa_to_quat(motion(np.arange(w + 1) / FPS))
    pair = np.stack([arms[:w], arms[1:]])
    frames = slice(w - 6, w)
    hands, us = g.predict_windows_quat(pair, frames, ood_from=[0, 10])
    assert hands.shape == (2, 6, 2, 16, 4)
    for i in range(2):
        one, _ = g.predict_window_quat(pair[i], frames, ood_from=[0, 10][i], quats=True)
        np.testing.assert_allclose(hands[i], one, atol=2e-5)  # batch 2 sums in another order (float32)
    assert us == [None, None]  # the random model carries no b2h.ood
    with pytest.raises(ValueError, match="arms_q: expected shape"):
        g.predict_windows_quat(arms[:w], frames)
    with pytest.raises(ValueError, match="ood_from: expected one start per window"):
        g.predict_windows_quat(pair, frames, ood_from=[0])
    bad = pair.copy()
    bad[1, 3, 2] = rng.normal(size=4)  # not a unit quaternion
    with pytest.raises(ValueError, match="unit quaternions"):
        g.predict_windows_quat(bad, frames)


def test_speculate_serves_every_other_window_from_the_call_before(gen):
    """With speculate on, every other due window is the one computed ahead (half the network calls), and
    the stream stays close to the plain one: the newest arm frame of each window is extrapolated."""
    calls = {"n": 0}

    class Counting:
        def __init__(self, g):
            self._g = g

        def __getattr__(self, name):
            return getattr(self._g, name)

        def with_window(self, w):
            return Counting(self._g.with_window(w))

        def predict_window_quat(self, *a, **kw):
            calls["n"] += 1
            return self._g.predict_window_quat(*a, **kw)

        def predict_windows_quat(self, *a, **kw):
            calls["n"] += 1
            return self._g.predict_windows_quat(*a, **kw)

    times = np.arange(240) / 60.0
    outs = {}
    for spec in (False, True):
        calls["n"] = 0
        s = StreamingInference(Counting(gen), StreamConfig(speculate=spec), rate_hz=60.0)
        outs[spec] = run_stream(s, times)
        c = s.metrics.counters
        if spec:
            assert c["speculative_windows"] == pytest.approx(c["inferences"] / 2, abs=2)
            assert calls["n"] == pytest.approx(c["inferences"] / 2, abs=2)
            assert c["speculative_missed"] == 0
        else:
            assert calls["n"] == c["inferences"] > 100 and c["speculative_windows"] == 0
    live = [i for i, o in enumerate(outs[False]) if o.status == "ok"]
    assert len(live) > 150 and all(outs[True][i].status == "ok" for i in live)
    q0 = np.stack([aa_to_quat(outs[False][i].hands_aa) for i in live])
    q1 = np.stack([aa_to_quat(outs[True][i].hands_aa) for i in live])
    diff_deg = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(q0 * q1, -1)), 0, 1)))
    assert 0.0 < float(diff_deg.mean()) < 0.1, float(diff_deg.mean())  # 0.010 deg when written
    assert max_step_deg([outs[True][i] for i in live]) < 1.1 * max_step_deg([outs[False][i] for i in live]) + 0.1


def test_speculate_on_the_worker_thread_and_its_limits(gen):
    import time

    s = StreamingInference(gen, StreamConfig(speculate=True), rate_hz=60.0)
    s.start_worker()
    try:
        t0 = time.monotonic()
        for k in range(150):
            now = t0 + k / 60.0
            while time.monotonic() < now:
                time.sleep(0.001)
            s.push(frame(k / 60.0, arrival=now))
            s.step(now)
    finally:
        s.stop_worker()
    c = s.metrics.counters
    assert c["model_errors"] == 0 and c["inferences"] > 40
    assert c["speculative_windows"] >= 0.3 * c["inferences"], dict(c)
    with pytest.raises(ValueError, match="speculate needs one window per model frame"):
        StreamingInference(gen, StreamConfig(speculate=True, infer_every_ticks=4), rate_hz=60.0)
    with pytest.raises(ValueError, match='stream.speculate must be true, false or "auto"'):
        StreamingInference(gen, StreamConfig(speculate=1), rate_hz=60.0)

    class OneWindowOnly:
        window_frames, fps = gen.window_frames, gen.fps

        def predict_window_quat(self, *a, **kw):
            return gen.predict_window_quat(*a, **kw)

    with pytest.raises(ValueError, match="batch of windows"):
        StreamingInference(OneWindowOnly(), StreamConfig(speculate=True), rate_hz=60.0)
    s = StreamingInference(OneWindowOnly(), StreamConfig(), rate_hz=60.0)  # "auto": off, the plain fade
    assert (s.cfg.speculate, s.cfg.blend_ticks) == (False, 2)


def test_infer_every_ticks_has_an_upper_bound():
    """1000 ticks between windows (16 s at 60 Hz: hands frozen) was accepted."""
    from b2h_robot.node.stream import MAX_INFER_EVERY_TICKS

    for bad in (-1, MAX_INFER_EVERY_TICKS + 1, 1000, True, 2.0):
        with pytest.raises(ValueError, match=r"stream.infer_every_ticks must be an integer from 1 to 120 \(0 = auto"):
            StreamConfig(infer_every_ticks=bad).validate()
    for ok in (0, 1, 4, MAX_INFER_EVERY_TICKS):
        StreamConfig(infer_every_ticks=ok).validate()
