"""A model that fails its windows: the generator names the model file and its output, the node tells the user (the
first failure, then counted, then a summary), the hands stay at rest, and a run whose every window failed exits 1.
Also the limits on onnxruntime threads and on the stream's history."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from b2h_robot.cli.main import main
from b2h_robot.common.validate import ConfigError
from b2h_robot.formats.clip import Clip, load_clip, save_clip
from b2h_robot.model import HandGenerator
from b2h_robot.model.generator import max_threads
from b2h_robot.node.config import parse_config
from b2h_robot.node.log import setup_logging
from b2h_robot.node.loop import Node, StreamDriver
from b2h_robot.node.stream import (
    MAX_HISTORY_SAMPLES,
    MODEL_ERROR_LOG_EVERY_S,
    StreamConfig,
    StreamingInference,
    rest_hands,
)
from b2h_robot.profiles.hand import load_hand_profile
from b2h_robot.sinks.record import RecordSink
from b2h_robot.sources.base import ArmFrame
from b2h_robot.sources.replay import ReplaySource

FPS = 30.0


def _broken_copy(dst, kind: str):
    """The shipped small model (its metadata and names) with its output ``hands_6d`` made bad: times NaN, times inf,
    or cut to 96 of its 192 channels."""
    onnx = pytest.importorskip("onnx", reason="editing a model's graph needs the onnx package (train extra)")
    from onnx import helper, numpy_helper

    from b2h_robot.model import metadata as md

    proto = onnx.load(str(HandGenerator("small").path))
    g = proto.graph
    for node in g.node:
        for i, name in enumerate(node.output):
            if name == md.OUTPUT_NAME:
                node.output[i] = "raw_hands"
    if kind == "channels":
        for name, v in (("starts", 0), ("ends", 96), ("axes", 2)):
            g.initializer.append(numpy_helper.from_array(np.array([v], np.int64), f"cut_{name}"))
        g.node.append(helper.make_node("Slice", ["raw_hands", "cut_starts", "cut_ends", "cut_axes"], [md.OUTPUT_NAME]))
    else:
        k = np.array([np.nan if kind == "nan" else np.inf], np.float32)
        g.initializer.append(numpy_helper.from_array(k, "bad_k"))
        g.node.append(helper.make_node("Mul", ["raw_hands", "bad_k"], [md.OUTPUT_NAME]))
    onnx.save(proto, str(dst))
    return dst


@pytest.fixture(scope="module")
def broken(tmp_path_factory):
    d = tmp_path_factory.mktemp("broken")
    return {k: _broken_copy(d / f"{k}_out.onnx", k) for k in ("nan", "inf", "channels")}


def _arms(n: int) -> np.ndarray:
    t = np.arange(n) / FPS
    arms = np.zeros((n, 6, 3))
    arms[:, 2, 2] = -1.1 + 0.5 * np.sin(2.0 * t)
    arms[:, 3, 2] = 1.1 - 0.5 * np.sin(2.0 * t)
    arms[:, 4, 1] = 0.8 * np.sin(3.0 * t)
    return arms


@pytest.fixture
def clip(tmp_path):
    return save_clip(Clip(fps=FPS, arms=_arms(90)), tmp_path / "clip.npz")


def _logs(err: str) -> list[dict]:
    return [json.loads(x) for x in err.splitlines() if x.startswith("{")]


# -- the generator --------------------------------------------------------------------------------


@pytest.mark.parametrize("kind, words", [("nan", "non-finite value(s) (NaN or inf) in output of shape"),
                                         ("inf", "non-finite value(s) (NaN or inf) in output of shape"),
                                         ("channels", "expected shape")])  # fmt: skip
def test_a_bad_model_output_names_the_model_and_says_output(broken, kind, words):
    g = HandGenerator(broken[kind])
    w = g.window_frames
    arms = _arms(w)
    for call in (lambda: g.predict_window_quat(arms, slice(w - 6, w)),
                 lambda: g.predict_long(_arms(100)),
                 lambda: g.predict(arms)):  # fmt: skip
        with pytest.raises(ValueError) as e:
            call()
        msg = str(e.value)
        assert str(broken[kind]) in msg and "model output 'hands_6d'" in msg and words in msg, msg
        assert "in input" not in msg, msg
    # the input checks still say input
    with pytest.raises(ValueError, match=r"arms_aa: 1 non-finite value\(s\) \(NaN or inf\) in input"):
        g.predict(np.where(np.arange(arms.size).reshape(arms.shape) == 5, np.nan, arms))


def test_max_threads_is_the_cpus_this_process_may_use(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {3}, raising=False)  # a 1-CPU affinity mask
    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    assert max_threads() == 1
    monkeypatch.delattr(os, "sched_getaffinity")  # macOS, Windows: no affinity call
    assert max_threads() == 8
    monkeypatch.setattr(os, "cpu_count", lambda: None)  # the count is unknown
    assert max_threads() == 1


def test_threads_are_at_most_the_cpu_count(tmp_path, capsys):
    n = max_threads()
    assert 1 <= n <= (os.cpu_count() or 1)
    assert HandGenerator("small", intra_op_threads=n).window_frames > 0  # the limit itself is fine, and 0 (auto)
    assert HandGenerator("small", intra_op_threads=0).window_frames > 0
    for bad in (n + 1, 100000, -1, 1.5, True):
        with pytest.raises(ValueError, match=rf"intra_op_threads must be an integer in \[0, {n}\].*CPU count"):
            HandGenerator("small", intra_op_threads=bad)
    clip = save_clip(Clip(fps=FPS, arms=_arms(60), hands=np.zeros((60, 2, 16, 3))), tmp_path / "in.npz")
    assert main(["eval", "--data", str(clip), "--lookahead", "off", "--threads", "100000"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("b2h-robot eval: --threads must be >= 1 and at most this machine's CPU count") and \
        "100000" in err and "Traceback" not in err, err  # fmt: skip


def test_config_refuses_threads_above_the_cpu_count_and_a_huge_history(tmp_path, capsys):
    base = {"source": {"uri": f"replay:{tmp_path / 'x.npz'}"}}
    assert parse_config({**base, "model": {"threads": max_threads()}}, "x.toml").model_threads == max_threads()
    with pytest.raises(ConfigError) as e:
        parse_config({**base, "model": {"threads": 100000}}, "x.toml")
    msg = str(e.value)
    assert "x.toml" in msg and "model.threads" in msg and "100000" in msg and "CPU count" in msg, msg
    assert parse_config({**base, "stream": {"history_samples": MAX_HISTORY_SAMPLES}}, "x.toml")
    with pytest.raises(ConfigError) as e:
        parse_config({**base, "stream": {"history_samples": 10_000_000_000}}, "x.toml")
    msg = str(e.value)
    assert "x.toml" in msg and "stream.history_samples" in msg and "10000000000" in msg, msg
    with pytest.raises(ValueError, match="history_samples"):
        StreamConfig(history_samples=MAX_HISTORY_SAMPLES + 1).validate()
    # the command line: one line, exit 2, no MemoryError traceback
    for body, field in (("[model]\nthreads = 100000\n", "model.threads"),
                        ("[stream]\nhistory_samples = 10000000000\n", "stream.history_samples")):  # fmt: skip
        cfg = tmp_path / "x.toml"
        cfg.write_text(f'[source]\nuri = "replay:{tmp_path / "x.npz"}?speed=0"\n' + body)
        assert main(["run", "--config", str(cfg)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("b2h-robot run: ") and field in err and str(cfg) in err, err
        assert "Traceback" not in err and "MemoryError" not in err, err


# -- the node -------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["nan", "inf", "channels"])
def test_a_run_whose_every_window_fails_warns_stays_at_rest_and_exits_1(broken, clip, tmp_path, capsys, kind):
    model = str(broken[kind])
    rec, metrics = tmp_path / "out.npz", tmp_path / "m.json"
    rc = main(["run", "--model", model, "--source", f"replay:{clip}?speed=0", "--sink",
               f"record:{rec}?hands=leap_right", "--metrics-out", str(metrics), "--log-level", "info",
               "--log-format", "json"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 1, err
    logs = _logs(err)
    first = [x for x in logs if x["event"] == "model_error"]
    assert len(first) == 1 and first[0]["level"] == "warning" and first[0]["model"] == model, err
    assert model in first[0]["error"] and "model output 'hands_6d'" in first[0]["error"], first
    (summary,) = [x for x in logs if x["event"] == "model_error_summary"]
    assert summary["level"] == "error" and summary["model"] == model and summary["windows_ok"] == 0
    m = json.loads(metrics.read_text())
    assert summary["failed_windows"] == m["counters"]["model_errors"] > 30, (summary, m["counters"])
    assert m["counters"].get("inferences", 0) == 0
    assert m["failed"].startswith(f"model {model}: every window failed") and "model output" in m["failed"]
    assert logs[-1]["event"] == "node_stopped" and logs[-1]["failed"] == m["failed"]
    # the hands stayed at rest, and the robot's commands within its safe limits, all the run
    out = load_clip(rec)
    assert out.n_frames == m["frames_out"] > 100
    np.testing.assert_allclose(out.hands, np.broadcast_to(rest_hands("relaxed"), out.hands.shape), atol=1e-5)
    prof = load_hand_profile("leap_right")
    q = out.extra["robot_leap_right"]
    assert np.isfinite(q).all() and (q >= prof.safe_lower_rad - 1e-9).all() and (q <= prof.safe_upper_rad + 1e-9).all()


def test_a_paced_run_reports_the_worker_thread_s_model_errors(broken, tmp_path, capsys):
    """Live input: the model runs on the worker thread; its errors reach the log the same way."""
    clip = save_clip(Clip(fps=FPS, arms=_arms(24)), tmp_path / "short.npz")  # 0.8 s at speed 1
    model = str(broken["nan"])
    rc = main(["run", "--model", model, "--source", f"replay:{clip}", "--sink", f"record:{tmp_path / 'o.npz'}",
               "--log-level", "warning", "--log-format", "json"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 1, err
    logs = _logs(err)
    first = [x for x in logs if x["event"] == "model_error"]
    assert len(first) == 1 and model in first[0]["error"] and "in output of shape" in first[0]["error"], err
    assert any(x["event"] == "model_error_summary" and x["windows_ok"] == 0 for x in logs), err
    assert np.allclose(load_clip(tmp_path / "o.npz").hands, rest_hands("relaxed"), atol=1e-5)


class _Flaky:
    """The shipped model, but every window after the first ``fail_from`` fails (as a broken graph would)."""

    ERROR = "flaky.onnx: model output 'hands_6d': 1 non-finite value(s) (NaN or inf) in output of shape (1, 6, 192)"

    def __init__(self, gen: HandGenerator, fail_from: int) -> None:
        self.gen, self.fail_from, self.calls = gen, fail_from, 0
        self.window_frames, self.fps, self.path = gen.window_frames, gen.fps, "flaky.onnx"
        self.stream_window_frames = gen.stream_window_frames

    def with_window(self, w):
        self.gen = self.gen.with_window(w)
        self.window_frames = w
        return self

    def predict_window_quat(self, arms, frames, **kw):
        self.calls += 1
        if self.calls > self.fail_from:
            raise ValueError(self.ERROR)
        return self.gen.predict_window_quat(arms, frames, **kw)


def test_model_errors_are_rate_limited_and_summed_up_and_some_good_windows_pass(capsys):
    setup_logging("info", "json")
    gen = _Flaky(HandGenerator("small"), fail_from=5)
    stream = StreamingInference(gen, StreamConfig(speculate=False, ood_prior=False))
    wall = [100.0]
    stream._log_clock = lambda: wall[0]  # the rate limit's clock, moved by hand: 0.1 s a tick
    arms = _arms(150)
    for i in range(150):
        stream.push(ArmFrame(t_s=i / FPS, arms_aa=arms[i], t_arrival_s=i / FPS))
        stream.step(i / FPS)
        wall[0] = 100.0 + 0.1 * i  # 15 s of wall time over the run
    logs = _logs(capsys.readouterr().err)
    assert [x for x in logs if x["event"] == "model_error"][0]["model"] == "flaky.onnx"
    assert sum(x["event"] == "model_error" for x in logs) == 1
    counted = [x for x in logs if x["event"] == "model_errors"]
    n_failed = stream.metrics.counters["model_errors"]
    assert n_failed > 60 and stream.metrics.counters["inferences"] == 5  # a window every other tick (k = 2)
    # one count at most every MODEL_ERROR_LOG_EVERY_S (15 s of wall time: 2 or 3), not one line per window
    assert 2 <= len(counted) <= 15 / MODEL_ERROR_LOG_EVERY_S, counted
    assert all(x["level"] == "warning" and x["model"] == "flaky.onnx" and x["windows_ok"] == 5 for x in counted)
    assert counted[-1]["failed_windows_total"] == 1 + sum(x["failed_windows"] for x in counted) <= n_failed
    s = stream.model_error_summary()
    assert s == {"model": "flaky.onnx", "failed_windows": n_failed, "windows_ok": 5,
                 "first_error": _Flaky.ERROR, "last_error": _Flaky.ERROR}  # fmt: skip
    # some windows joined the output: the node sums the errors up, but the run has not failed
    node = Node(StreamDriver(ReplaySource(Clip(fps=FPS, arms=arms), speed=0), stream), [])
    node._report_model_errors()
    (summary,) = [x for x in _logs(capsys.readouterr().err) if x["event"] == "model_error_summary"]
    assert summary["level"] == "warning" and summary["failed_windows"] == n_failed and node.failed is None


def test_a_failed_window_is_tried_again_at_the_next_due_tick_not_every_tick(capsys):
    gen = _Flaky(HandGenerator("small"), fail_from=0)
    stream = StreamingInference(gen, StreamConfig(speculate=False, ood_prior=False), rate_hz=60.0)
    arms = _arms(60)
    for i in range(120):  # 2 s at 60 Hz, 30 fps input: one window due per model frame
        if i % 2 == 0:
            stream.push(ArmFrame(t_s=i / 60, arms_aa=arms[i // 2], t_arrival_s=i / 60))
        out = stream.step(i / 60)
        np.testing.assert_allclose(out.hands_aa, rest_hands("relaxed"), atol=1e-5)
    assert 55 <= gen.calls <= 61 and stream.metrics.counters["model_errors"] == gen.calls


def test_a_model_error_in_a_record_node_run_in_process(broken, clip, tmp_path):
    """Node.run with a RecordSink: the failure is in the metrics, and the recording is complete."""
    stream = StreamingInference(HandGenerator(broken["nan"]))
    node = Node(StreamDriver(ReplaySource(load_clip(clip), speed=0), stream), [RecordSink(tmp_path / "r.npz")])
    m = node.run()
    assert m["failed"] and str(broken["nan"]) in m["failed"] and m["counters"]["model_errors"] > 0
    assert load_clip(tmp_path / "r.npz").n_frames == m["frames_out"]


class _Outage(_Flaky):
    """The shipped model failing calls ``fail_from`` < n <= ``fail_to`` only: a model that breaks, then recovers."""

    def __init__(self, gen: HandGenerator, fail_from: int, fail_to: int) -> None:
        super().__init__(gen, fail_from)
        self.fail_to = fail_to

    def predict_window_quat(self, arms, frames, **kw):
        self.calls += 1
        if self.fail_from < self.calls <= self.fail_to:
            raise ValueError(self.ERROR)
        return self.gen.predict_window_quat(arms, frames, **kw)


def test_a_model_that_keeps_failing_mid_run_eases_the_hands_to_rest_and_back():
    """Live input, the model failing for 1.5 s after two good seconds: the hands hold the last good pose for
    stall_timeout_s, ease to rest (status stalled, counted once in model_stalls), and come back once it recovers."""
    gen = _Outage(HandGenerator("small"), fail_from=60, fail_to=105)  # calls 61..105 fail (one per 2 ticks)
    stream = StreamingInference(gen, StreamConfig(speculate=False, ood_prior=False), rate_hz=60.0)
    rest = rest_hands("relaxed")
    arms = _arms(180)
    outs, calls = [], []
    for i in range(360):  # 6 s at 60 Hz, 30 fps input
        if i % 2 == 0:
            stream.push(ArmFrame(t_s=i / 60, arms_aa=arms[i // 2], t_arrival_s=i / 60))
        outs.append(stream.step(i / 60))
        calls.append(gen.calls)
    status = [o.status for o in outs]
    dist = [float(np.abs(o.hands_aa - rest).max()) for o in outs]
    t_fail = calls.index(61)  # the tick of the first failed window
    t_back = calls.index(106)  # the first good one after the outage
    assert status[t_fail - 1] == "ok" and dist[t_fail - 1] > 0.05  # live hands before it
    # for stall_timeout_s (0.25 s, 15 ticks) the last good pose holds; then ease_s (0.5 s, 30 ticks) to rest
    assert status[t_fail + 10] == "ok" and dist[t_fail + 10] > 0.05
    assert status[t_fail + 20] == "stalled"
    assert all(d < 1e-4 for d in dist[t_fail + 50 : t_back])
    assert stream.metrics.counters["model_stalls"] == 1 and stream.metrics.counters["model_errors"] == 45
    assert status[-1] == "ok" and dist[-1] > 0.05  # recovered: live again, eased back in
