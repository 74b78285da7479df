"""The mujoco: sink: URI options, lockstep writes of NodeFrames with RobotCommands, metrics, video on close."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the [sim] extra (mujoco) is not installed")

from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.retarget.command import RobotCommand  # noqa: E402
from b2h_robot.sinks.base import NodeFrame, Sink  # noqa: E402
from b2h_robot.sinks.mujoco import MujocoSink, from_uri  # noqa: E402


def _frame(k: int, profiles, rate=60.0, status="ok"):
    t = k / rate
    robot = {}
    for p in profiles:
        w = 0.5 - 0.5 * np.cos(2 * np.pi * 0.5 * t)
        q = np.clip(p.rest_rad + w * (0.7 * p.upper_rad - p.rest_rad), p.lower_rad, p.upper_rad)
        robot[p.name] = RobotCommand(hand=p.name, joint_names=p.joint_names, q_rad=q, t_s=t)
    arms = np.zeros((6, 3))
    arms[4] = [0.0, -0.8 * w, 0.0] if profiles else [0, 0, 0]
    return NodeFrame(seq=k, t_s=t, arms_aa=arms, hands_aa=np.zeros((2, 16, 3)), robot=robot, status=status)


def test_uri_parsing_and_errors():
    s = from_uri("mujoco:leap_right?fps=24&width=320&height=240&substeps=6&rate=50&compose=0")
    assert isinstance(s, Sink) and isinstance(s, MujocoSink)
    assert s.hand == "leap_right" and s.hands == ("leap_right",)
    assert (s.fps, s.width, s.height, s.substeps, s.rate_hz, s.compose) == (24.0, 320, 240, 6, 50.0, False)
    two = from_uri("mujoco:two_hands")
    assert two.hand is None and two.hands == ("leap_left", "leap_right")
    assert two.name == "mujoco:two_hands"
    for bad, msg in [
        ("mujoco:leap_right?fsp=30", "unknown parameter 'fsp'"),
        ("mujoco:leap_right?fps=abc", "parameter 'fps' must be a finite number, got 'abc'"),
        ("mujoco:leap_right?width=0", r"parameter 'width' must be in \[16, 4096\], got 0"),
        ("mujoco:leap_right?render=out.avi", "mp4"),
        ("mujoco:leap_right?viewer=maybe", "viewer"),
        ("mujoco:", "names no hand"),
        ("record:x.npz", "scheme"),
        ("mujoco:two_hands?menagerie=1", "single hands"),
    ]:
        with pytest.raises(ValueError, match=msg):
            from_uri(bad)
    with pytest.raises(Exception, match="no_such_hand"):
        from_uri("mujoco:no_such_hand")


def test_single_hand_sink_tracks_commands_and_reports_metrics():
    prof = load_hand_profile("amazinghand_right")
    s = from_uri("mujoco:amazinghand_right")
    s.open()
    for k in range(90):
        s.write(_frame(k, [prof]))
    m = s.metrics()
    s.close()
    s.close()  # safe twice
    assert m["frames"] == 90 and m["missing_commands"] == 0 and m["dt_mismatch"] == 0
    assert m["sim_time_s"] == pytest.approx(1.5)
    tr = m["tracking"]["amazinghand_right"]
    assert tr["n_ticks"] == 90 and tr["max_deg"] < 3.0
    assert set(tr["per_joint"]) == set(prof.joint_names)
    log = s.logs()["amazinghand_right"]
    t, cmd, _ = log.arrays()
    np.testing.assert_allclose(t, np.arange(90) / 60)
    np.testing.assert_allclose(cmd[-1], _frame(89, [prof]).robot["amazinghand_right"].q_rad)
    with pytest.raises(RuntimeError, match="after close"):
        s.write(_frame(90, [prof]))


def test_a_profile_name_resolves_its_own_mjcf_in_sim():
    """``mujoco:allegro_right`` / ``mujoco:shadow_right`` and their left hands load sim/<name>.xml (no Menagerie
    needed), like ``mujoco:leap_right``; a Shadow command reaches the simulated joints on either side."""
    from b2h_robot.resources import resource_path

    for name in ("allegro_right", "allegro_left", "shadow_right", "shadow_left", "leap_right"):
        s = from_uri(f"mujoco:{name}")
        s.open()
        assert s.hands == (name,)
        assert s.scene.source == str(resource_path("sim", load_hand_profile(name).sim.mjcf))
        if name.startswith("shadow_"):
            prof = load_hand_profile(name)
            q = prof.rest_rad.copy()
            mfj3 = prof.joint_index(("rh_" if name.endswith("right") else "lh_") + "MFJ3")  # the vendor's names
            q[mfj3] = 1.0
            for k in range(60):
                cmd = RobotCommand(hand=name, joint_names=prof.joint_names, q_rad=q, t_s=k / 60)
                s.write(NodeFrame(seq=k, t_s=k / 60, arms_aa=np.zeros((6, 3)), hands_aa=np.zeros((2, 16, 3)),
                                  robot={name: cmd}, status="ok"))  # fmt: skip
            mf = s.scene.joint_positions(name)[mfj3]
            assert mf == pytest.approx(1.0, abs=0.03)
        s.close()


def test_wrong_joint_names_are_refused_and_missing_commands_counted():
    prof = load_hand_profile("leap_right")
    s = from_uri("mujoco:leap_right")
    s.write(_frame(0, []))  # no command for leap_right: the sim holds its last target
    assert s.metrics()["missing_commands"] == 1
    bad = RobotCommand("leap_right", tuple(reversed(prof.joint_names)), prof.rest_rad, 0.0)
    with pytest.raises(ValueError, match="joints"):
        s.write(NodeFrame(1, 1 / 60, np.zeros((6, 3)), np.zeros((2, 16, 3)), {"leap_right": bad}))
    s.close()


def test_two_hands_sink_renders_a_composed_video_and_pngs(tmp_path):
    profs = [load_hand_profile(n) for n in ("leap_left", "leap_right")]
    vid, frames = tmp_path / "demo.mp4", tmp_path / "frames"
    s = from_uri(f"mujoco:two_hands?render={vid}&frames={frames}&fps=30&width=160&height=120")
    try:
        s.open()
    except RuntimeError as e:
        pytest.skip(f"offscreen rendering unavailable: {e}")
    for k in range(20):
        s.write(_frame(k, profs))
    s.go_rest()
    s.close()
    m = s.metrics()
    assert m["frames"] == 20
    assert m["rendered"] == 10  # 60 Hz ticks sampled at 30 fps
    assert set(m["tracking"]) == {"leap_left", "leap_right"}
    from b2h_robot.sim.render import read_video

    video, fps = read_video(vid)
    assert video.shape == (10, 120, 160, 3)  # the arm panel beside the sim, inside the requested frame
    assert fps == pytest.approx(30.0)
    pngs = sorted(frames.glob("frame_*.png"))
    assert len(pngs) == 10


def test_the_sink_registry_builds_this_sink():
    from b2h_robot.sinks.registry import make_sink

    s = make_sink("mujoco:gripper_sts3215?substeps=4")
    assert isinstance(s, MujocoSink) and s.hands == ("gripper_sts3215",) and s.substeps == 4
    s.close()


def test_sim_dt_follows_the_node_rate(tmp_path):
    """build_node calls set_rate: a node at 30 Hz steps the sim by 1/30 s per tick, without a rate= option."""
    from b2h_robot.formats.clip import Clip, save_clip
    from b2h_robot.model import HandGenerator
    from b2h_robot.node.build import build_node
    from b2h_robot.node.config import parse_config

    t = np.arange(45)[:, None, None] / 30.0
    arms = (np.array([[0.0, 0.0, 0.1], [0.0, 0.0, -0.1], [0.2, 0.3, -1.0], [0.2, -0.3, 1.0], [0.0, -1.0, 0.0],
                      [0.0, 1.0, 0.0]]) + 0.2 * np.sin(2 * np.pi * t)).astype(np.float32)  # fmt: skip
    clip = save_clip(Clip(fps=30.0, arms=arms, meta={"source": "test"}), tmp_path / "arms.npz")
    raw = {"source": {"uri": f"replay:{clip}?speed=0"}, "sinks": {"uris": ["mujoco:amazinghand_right"]},
           "node": {"rate_hz": 30}}  # fmt: skip
    node = build_node(parse_config(raw, "test"), generator=HandGenerator())
    (sink,) = node.sinks
    assert sink.rate_hz == 30.0
    node.run()
    m = sink.metrics()
    assert sink.scene.dt_s == pytest.approx(1 / 30.0)
    assert m["frames"] >= 40 and m["dt_mismatch"] == 0, m
    assert sink.scene.time_s == pytest.approx(m["frames"] / 30.0, abs=1e-9)
    # standalone default, an explicit rate that disagrees with the node, and a change after open
    s = MujocoSink("amazinghand_right")
    assert s.rate_hz == 60.0
    s.set_rate(90)
    assert s.rate_hz == 90.0
    with pytest.raises(ValueError, match="rate_hz=0"):
        s.set_rate(0)
    with pytest.raises(ValueError, match="rate=50 disagrees with the node rate 60"):
        from_uri("mujoco:amazinghand_right?rate=50").set_rate(60)
    from_uri("mujoco:amazinghand_right?rate=60").set_rate(60)  # agreeing: fine
    s.open()
    with pytest.raises(RuntimeError, match="after open"):
        s.set_rate(30)
    s.close()


def test_a_wrong_camera_is_refused_without_render_too(tmp_path, capsys):
    """QA: ``mujoco:two_hands?camera=nope`` ran and exited 0 when nothing was rendered (refused only with render=)."""
    from b2h_robot.cli.main import main
    from b2h_robot.formats.clip import Clip, save_clip

    arms = np.zeros((30, 6, 3))
    clip = save_clip(Clip(fps=30.0, arms=arms, hands=np.zeros((30, 2, 16, 3))), tmp_path / "c.npz")
    assert main(["run", "--source", f"replay:{clip}?speed=0", "--sink", "mujoco:two_hands?camera=nope",
                 "--duration", "0.5", "--log-level", "error"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "mujoco:two_hands: option camera='nope' not in the model; cameras: [" in err and "three_quarter" in err
    assert main(["run", "--source", f"replay:{clip}?speed=0", "--sink", "mujoco:two_hands?camera=top",
                 "--duration", "0.5", "--log-level", "error"]) == 0  # fmt: skip
