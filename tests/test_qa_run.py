"""QA findings on ``run``, its sinks, ``hw`` and the model metadata: each refused at start with one line naming the
option and the value, or made to work."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from b2h_robot.cli.main import main
from b2h_robot.formats.clip import Clip, save_clip


def _clip(tmp_path: Path, name: str = "in.npz") -> Path:
    t = np.arange(60) / 30.0
    arms = np.zeros((60, 6, 3))
    arms[:, 2, 2] = -1.0 + 0.3 * np.sin(t)
    return save_clip(Clip(fps=30.0, arms=arms, hands=np.zeros((60, 2, 16, 3))), tmp_path / name)


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ------------------------------------------------------------------ run: outputs against inputs and each other


def test_run_refuses_outputs_that_overwrite_its_input_or_each_other(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    clip = _clip(tmp_path, "victim.npz")
    before = _digest(clip)
    src = ["--source", "replay:victim.npz?speed=0", "--duration", "1", "--log-level", "error"]
    cfg = tmp_path / "node.toml"
    cfg.write_text('[source]\nuri = "replay:victim.npz?speed=0"\n')
    cases = [
        (["--sink", "record:victim.npz"], "record:victim.npz: victim.npz is the replay source's file"),
        (["--sink", "record:./sub/../victim.npz"], "the replay source's file"),  # another spelling
        (["--metrics-out", "victim.npz"], "--metrics-out: victim.npz is the replay source's file"),
        (["--profile", "victim.npz"], "--profile: victim.npz is the replay source's file"),
        (["--sink", "record:dupm.npz", "--metrics-out", "dupm.npz"], "--metrics-out: dupm.npz is also record:dupm"),
        (["--sink", "record:dupp.npz", "--profile", "dupp.npz"], "--profile: dupp.npz is also record:dupp.npz"),
        (["--metrics-out", "same.json", "--profile", "same.json"], "--profile: same.json is also --metrics-out"),
        (["--sink", "record:a.npz", "--sink", f"record:{tmp_path}/a.npz"], "a.npz is also record:a.npz's file"),
        (["--config", str(cfg), "--metrics-out", str(cfg)], "is the config file"),
        (["--model", "small", "--metrics-out", str(tmp_path / "m.json"), "--profile",
          str(Path(__file__).resolve().parents[1] / "models" / "b2h_small.onnx")], "is the model"),
    ]  # fmt: skip
    for extra, words in cases:
        capsys.readouterr()
        assert main(["run", *src, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert words in err, (extra, err)
        assert err.startswith("b2h-robot run: ") and "Traceback" not in err
    assert _digest(clip) == before  # the input is as it was
    for name in ("dupm.npz", "dupp.npz", "same.json", "a.npz", "m.json"):
        assert not (tmp_path / name).exists(), name  # refused before anything was written
    assert "uri" in cfg.read_text()


def test_run_refuses_a_video_over_a_recording_and_a_calibration_over_the_metrics(tmp_path, capsys, monkeypatch):
    pytest.importorskip("mujoco")
    monkeypatch.chdir(tmp_path)
    _clip(tmp_path)
    assert main(["run", "--source", "replay:in.npz?speed=0", "--duration", "1", "--log-level", "error",
                 "--sink", "mujoco:leap_right?render=v.mp4", "--metrics-out", "v.mp4"]) == 2  # fmt: skip
    assert "--metrics-out: v.mp4 is also mujoco:leap_right: option render's file" in capsys.readouterr().err
    assert main(["run", "--source", "vmc://127.0.0.1:0?calibration_out=c.toml", "--duration", "1",
                 "--metrics-out", "c.toml"]) == 2  # fmt: skip
    assert "--metrics-out: c.toml is also vmc://127.0.0.1:0: option calibration_out's file" in capsys.readouterr().err
    assert not (tmp_path / "v.mp4").exists() and not (tmp_path / "c.toml").exists()


def test_run_refuses_outputs_over_an_arm_profile_file_and_a_planned_replay(tmp_path, capsys, monkeypatch):
    """Each source names the files it reads (``Source.input_paths``): an arm profile given by path and the clip a
    planned run replays are inputs like the streamed replay's clip."""
    import shutil

    from b2h_robot.sources.arm_profile import load_arm_profile

    monkeypatch.chdir(tmp_path)
    arm = tmp_path / "my_arm.toml"
    shutil.copy(load_arm_profile("nao").source_path, arm)
    before = _digest(arm)
    assert main(["run", "--source", f"udp://127.0.0.1:0?profile={arm}", "--duration", "1",
                 "--metrics-out", str(arm)]) == 2  # fmt: skip
    assert f"--metrics-out: {arm} is the source's arm profile (profile=)" in capsys.readouterr().err
    assert _digest(arm) == before
    clip = _clip(tmp_path, "plan.npz")
    before = _digest(clip)
    assert main(["run", "--mode", "planned", "--source", "replay:plan.npz?speed=0", "--duration", "1",
                 "--sink", "record:plan.npz"]) == 2  # fmt: skip
    assert "record:plan.npz: plan.npz is the replay source's file (replay:plan.npz)" in capsys.readouterr().err
    assert _digest(clip) == before


# ------------------------------------------------------------------ hw


def test_hw_calibrate_refuses_to_write_over_the_hand_profile_before_the_bus_is_touched(tmp_path, capsys):
    pytest.importorskip("scservo_sdk", reason="feetech-servo-sdk (the 'feetech' extra) is not installed")
    import shutil

    from b2h_robot.profiles import load_hand_profile
    from b2h_robot.testing import virtual_bus_for_profile

    prof = tmp_path / "gripper_sts3215.toml"
    shutil.copy(load_hand_profile("gripper_sts3215").source_path, prof)
    before = _digest(prof)
    with virtual_bus_for_profile("gripper_sts3215") as vb:
        (tmp_path / "link.toml").symlink_to(prof)
        for out in (str(prof), f"{tmp_path}/sub/../gripper_sts3215.toml", str(tmp_path / "link.toml")):
            assert main(["hw", "calibrate", "--port", vb.path, "--hand", str(prof), "--yes", "--range-seconds", "0.1",
                         "--out", out]) == 2  # fmt: skip
            err = capsys.readouterr().err
            assert f"--out: {out} is --hand {prof}'s profile ({prof})" in err and "Traceback" not in err, err
        assert sum(vb.emulator.stats.instructions.values()) == 0  # not even a ping
    assert _digest(prof) == before
    load_hand_profile(str(prof))  # still a hand profile


@pytest.mark.parametrize("action", [["ping"], ["status"], ["scan"], ["calibrate", "--yes"]])
def test_hw_with_a_simulation_only_hand_says_so(action, capsys):
    assert main(["hw", *action, "--port", "/dev/ttyNOPE", "--hand", "allegro_right"]) == 2
    err = capsys.readouterr().err
    assert "--hand allegro_right: allegro_right is a simulation-only profile (bus.protocol = 'none')" in err, err
    assert "or --hand PROFILE" not in err and "Traceback" not in err


# ------------------------------------------------------------------ mujoco sink: inset size, video fps


@pytest.mark.parametrize("query,size", [
    ("hand=leap&width=160&height=120", (160, 120)),
    ("hand=shadow&width=160&height=120", (160, 120)),
    ("hand=leap&width=64&height=480", (64, 480)),
    ("hand=leap&width=52&height=64", (52, 64)),  # the smallest frame the inset fits in
])  # fmt: skip
def test_upper_body_inset_is_scaled_to_fit_small_frames(tmp_path, capsys, query, size):
    pytest.importorskip("mujoco")
    from PIL import Image

    clip = _clip(tmp_path)
    frames = tmp_path / "frames"
    metrics = tmp_path / "m.json"
    assert main(["run", "--source", f"replay:{clip}?speed=0", "--duration", "0.3", "--log-level", "error",
                 "--sink", f"mujoco:upper_body?{query}&frames={frames}", "--metrics-out", str(metrics)]) == 0, \
        capsys.readouterr().err  # fmt: skip
    pngs = sorted(frames.glob("frame_*.png"))
    assert pngs and Image.open(pngs[0]).size == size


def test_upper_body_frame_too_small_for_the_inset_is_refused_at_start_naming_the_smallest(tmp_path):
    pytest.importorskip("mujoco")
    from b2h_robot.sinks.mujoco import from_uri, inset_height, smallest_inset_frame

    assert smallest_inset_frame() == (52, 64)
    assert inset_height(640, 480) == 240 and inset_height(1280, 960) == 480  # the default sizes as before
    for w, h in ((51, 64), (52, 63), (16, 16)):
        with pytest.raises(ValueError, match=rf"width={w}&height={h} leave no room .* at least width=52&height=64, "
                                             "or compose=0"):  # fmt: skip
            from_uri(f"mujoco:upper_body?hand=leap&render={tmp_path / 'v.mp4'}&width={w}&height={h}")
    from_uri(f"mujoco:upper_body?hand=leap&render={tmp_path / 'v.mp4'}&width=16&height=16&compose=0")
    from_uri("mujoco:upper_body?hand=leap&width=16&height=16")  # nothing rendered: no inset to fit


def test_render_fps_above_the_tick_rate_is_refused_at_start(tmp_path, capsys):
    pytest.importorskip("mujoco")
    from b2h_robot.sinks.mujoco import MujocoSink, from_uri

    clip = _clip(tmp_path)
    video = tmp_path / "r30.mp4"
    for fps in ("60", "120"):
        assert main(["run", "--source", f"replay:{clip}?speed=0", "--rate", "30", "--duration", "1", "--log-level",
                     "error", "--sink", f"mujoco:leap_right?render={video}&fps={fps}"]) == 2  # fmt: skip
        err = capsys.readouterr().err
        assert f"option fps={fps} is above the node's tick rate of 30 Hz" in err and "give fps <= 30" in err, err
    assert not video.exists()
    sink = from_uri(f"mujoco:leap_right?render={video}&fps=30")
    sink.set_rate(30)  # equal: one frame a tick
    with pytest.raises(ValueError, match="option fps=90 is above the option rate of 60 Hz"):
        from_uri(f"mujoco:leap_right?render={video}&fps=90&rate=60")
    with pytest.raises(ValueError, match="option fps=90 is above the tick rate of 60 Hz"):
        MujocoSink("leap_right", render=video, fps=90).open()  # standalone: 60 Hz
    slow = from_uri(f"mujoco:leap_right?render={video}&rate=20")
    assert slow.fps == 20  # the default 30 follows a slower rate
    from_uri("mujoco:leap_right?fps=120").set_rate(30)  # nothing rendered: fps unused


def test_render_fps_at_the_tick_rate_gives_a_real_time_video(tmp_path, capsys):
    pytest.importorskip("mujoco")
    import json

    clip = _clip(tmp_path)
    metrics = tmp_path / "m.json"
    assert main(["run", "--source", f"replay:{clip}?speed=0", "--rate", "30", "--duration", "1", "--log-level",
                 "error", "--sink", f"mujoco:leap_right?render={tmp_path / 'v.mp4'}&fps=30", "--metrics-out",
                 str(metrics)]) == 0  # fmt: skip
    (sink,) = json.loads(metrics.read_text())["sinks"].values()
    assert abs(sink["rendered"] / 30 - sink["frames"] / 30) < 0.05  # the video lasts as long as the run


# ------------------------------------------------------------------ record: the suffix in any case


def test_record_path_with_an_uppercase_suffix_is_written_as_given(tmp_path, capsys):
    import json

    from b2h_robot.formats.clip import load_clip
    from b2h_robot.sinks.record import from_uri
    from b2h_robot.sinks.record_mcap import available as mcap_available

    clip = _clip(tmp_path)
    metrics = tmp_path / "m.json"
    sinks = ["--sink", f"record:{tmp_path / 'UP.NPZ'}"]
    if mcap_available():
        sinks += ["--sink", f"record:{tmp_path / 'UP.MCAP'}"]
    assert main(["run", "--source", f"replay:{clip}?speed=0", "--duration", "0.5", "--log-level", "error", *sinks,
                 "--metrics-out", str(metrics)]) == 0, capsys.readouterr().err  # fmt: skip
    written = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("UP"))
    assert written == sorted(["UP.NPZ"] + (["UP.MCAP"] if len(sinks) > 2 else [])), written
    assert load_clip(tmp_path / "UP.NPZ").n_frames > 0
    rec = json.loads(metrics.read_text())["sinks"][f"record:{tmp_path / 'UP.NPZ'}"]
    assert rec["path"] == str(tmp_path / "UP.NPZ")
    assert from_uri("record:x.Npz").path.name == "x.Npz"


# ------------------------------------------------------------------ model metadata: b2h.fps


def _model_with_fps(tmp_path: Path, fps: str) -> Path:
    import onnx

    from b2h_robot.model import metadata as md
    from b2h_robot.model.generator import model_path

    proto = onnx.load(str(model_path("small")))
    for prop in proto.metadata_props:
        if prop.key == md.KEY_FPS:
            prop.value = fps
    dst = tmp_path / f"fps_{fps}.onnx"
    onnx.save(proto, str(dst))
    return dst


@pytest.mark.parametrize("fps,shown", [("nan", "nan"), ("1e6", "1e+06"), ("0", "0"), ("-30", "-30"), ("inf", "inf"),
                                       ("0.5", "0.5")])  # fmt: skip
def test_model_fps_metadata_obeys_the_one_frame_rate_rule(tmp_path, capsys, fps, shown):
    pytest.importorskip("onnx")
    from b2h_robot.model import HandGenerator

    model = _model_with_fps(tmp_path, fps)
    words = f"{model}: metadata 'b2h.fps' must be a plausible frame rate, 1 to 1000 fps, got {shown}"
    with pytest.raises(ValueError) as e:
        HandGenerator(model)
    assert str(e.value) == words
    clip = _clip(tmp_path)
    for argv in (["info", "--model", str(model)],
                 ["run", "--model", str(model), "--source", f"replay:{clip}?speed=0", "--duration", "0.5"]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err, (argv, err)


def test_model_fps_rule_is_the_clips_rule():
    """One rule, in common.rates: the clip format and the model metadata use the same function."""
    from b2h_robot.common import rates
    from b2h_robot.formats import clip
    from b2h_robot.model import metadata as md

    assert clip.fps_problem is rates.fps_problem and md.fps_problem is rates.fps_problem
    assert clip.FPS_RANGE is rates.FPS_RANGE


# ------------------------------------------------------------------ lookahead: the bound of the model's window


def test_run_lookahead_is_checked_against_the_models_streaming_window_naming_the_option(tmp_path, capsys, monkeypatch):
    from b2h_robot.model import HandGenerator

    monkeypatch.chdir(tmp_path)  # the default config's recording

    w = HandGenerator().stream_window_frames
    clip = _clip(tmp_path)
    cfg = tmp_path / "node.toml"
    cfg.write_text(f'[source]\nuri = "replay:{clip}?speed=0"\n[stream]\nlookahead_frames = {w}\n')
    words = f"must be an integer in [0, {w - 1}] frames (below the model's streaming window, {w} frames), got"
    for argv, where in (
        (["--source", f"replay:{clip}?speed=0", "--lookahead", "-1"], f"--lookahead: {words} -1"),
        (["--source", f"replay:{clip}?speed=0", "--lookahead", str(w)], f"--lookahead: {words} {w}"),
        (["--source", f"replay:{clip}?speed=0", "--lookahead", "40", "--mode", "planned"], f"--lookahead: {words} 40"),
        (["--config", str(cfg)], f"{cfg}: stream.lookahead_frames: {words} {w}"),
    ):
        assert main(["run", *argv, "--duration", "0.3", "--log-level", "error"]) == 2, argv
        err = capsys.readouterr().err
        assert err.splitlines()[0] == f"b2h-robot run: {where}", err
    assert main(["run", "--source", f"replay:{clip}?speed=0", "--lookahead", str(w - 1), "--duration", "0.3",
                 "--log-level", "error"]) == 0  # fmt: skip


def test_eval_lookahead_is_checked_against_the_models_streaming_window_naming_the_option(tmp_path, capsys):
    from b2h_robot.model import HandGenerator
    from b2h_robot.node.lookahead import parse_lookaheads, streaming_predictors

    w = HandGenerator().stream_window_frames
    clip = _clip(tmp_path)
    for text, words in ((f"0,{w + 8}", f"--lookahead: must be an integer in [0, {w - 1}] frames (below the model's "
                                       f"streaming window, {w} frames), got {w + 8}"),
                        ("0,-1", "--lookahead: each value must be a number of frames >= 0 (below the model's "
                                 "streaming window), got -1 in '0,-1'")):  # fmt: skip
        assert main(["eval", "--data", str(clip), "--lookahead", text]) == 2
        err = capsys.readouterr().err
        assert f"b2h-robot eval: {words}" in err.splitlines(), err
        assert "node starts" not in err and "[0, 63]" not in err
    assert parse_lookaheads("0,2,63") == [0, 2, 63]  # the model's window decides (streaming_predictors)
    with pytest.raises(ValueError, match=r"--lookahead: each value must be an integer in \[0, 31\] frames .* got 32"):
        parse_lookaheads("0,32", window=32)
    with pytest.raises(ValueError, match=rf"--lookahead: must be an integer in \[0, {w - 1}\]"):
        streaming_predictors(HandGenerator(), [0, 64])


def test_node_open_names_the_port_a_udp_source_got(tmp_path, capsys):
    """udp://HOST:0 binds a free port: the node_open event names that port (it logged ':0', the name the source
    had before it was opened)."""
    import json

    rc = main(["run", "--source", "udp://127.0.0.1:0?profile=nao", "--duration", "0.3", "--log-level", "info",
               "--log-format", "json", "--sink", f"record:{tmp_path / 'r.npz'}"])  # fmt: skip
    assert rc == 0
    events = [json.loads(ln) for ln in capsys.readouterr().err.splitlines() if ln.startswith("{")]
    opened = [e for e in events if e.get("event") == "node_open"]
    assert len(opened) == 1
    source = opened[0]["source"]
    assert source.startswith("udp://127.0.0.1:") and not source.endswith(":0"), source


@pytest.mark.parametrize(("argv", "words"), [
    (["--duration", "-1"], "--duration must be a positive number of seconds, got -1"),
    (["--duration", "nan"], "--duration must be a positive number of seconds, got nan"),
    (["--rate", "500"], "--rate must be in [30, 120] Hz, got 500"),
])
def test_duration_and_rate_are_named_as_typed(tmp_path, capsys, argv, words):
    """They read '--duration/--rate: duration_s must be ...' (the config field's name behind both options)."""
    assert main(["run", "--sink", f"record:{tmp_path / 'r.npz'}", *argv]) == 2
    err = capsys.readouterr().err
    assert f"b2h-robot run: {words}" in err and "duration_s" not in err and not (tmp_path / "r.npz").exists()
