"""Headless rendering: non-blank frames that show the pose, MP4 files that read back, composed demo frames."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the [sim] extra (mujoco) is not installed")

from b2h_robot.sim.render import (  # noqa: E402
    ArmPanel,
    SceneRenderer,
    VideoWriter,
    compose_frame,
    launch_viewer,
    read_video,
    save_png,
)
from b2h_robot.sim.scene import MujocoScene  # noqa: E402


@pytest.fixture(scope="module")
def scene_and_renderer():
    sc = MujocoScene.two_hands()
    try:
        r = SceneRenderer(sc, width=160, height=120)
    except RuntimeError as e:  # no EGL on this machine: rendering cannot be tested here
        pytest.skip(f"offscreen rendering unavailable: {e}")
    yield sc, r
    r.close()


def test_headless_render_is_not_blank_and_shows_the_pose(scene_and_renderer, tmp_path):
    sc, r = scene_and_renderer
    sc.reset()
    open_img = r.render()
    assert open_img.shape == (120, 160, 3) and open_img.dtype == np.uint8
    assert open_img.std() > 10  # not a flat colour
    assert len(np.unique(open_img.reshape(-1, 3), axis=0)) > 50
    prof = sc.hand("leap_right").profile
    fist = np.clip(prof.rest_rad + 0.8 * prof.upper_rad, prof.lower_rad, prof.upper_rad)
    fist[[prof.joint_index(j) for j in ("index_abd", "middle_abd", "ring_abd")]] = 0
    sc.reset({"leap_left": fist, "leap_right": fist})
    fist_img = r.render()
    assert np.mean(np.abs(fist_img.astype(int) - open_img.astype(int))) > 1.0
    p = save_png(tmp_path / "f.png", fist_img)
    assert p.stat().st_size > 1000


def test_mp4_is_written_and_reads_back(scene_and_renderer, tmp_path):
    sc, r = scene_and_renderer
    w = VideoWriter(tmp_path / "v.mp4", fps=30)
    for k in range(12):
        sc.step({})
        w.append(r.render())
        del k
    w.close()
    frames, fps = read_video(tmp_path / "v.mp4")
    assert frames.shape == (12, 120, 160, 3)
    assert fps == pytest.approx(30.0)
    assert frames.std() > 10
    with pytest.raises(ValueError, match=r"\.mp4"):
        VideoWriter(tmp_path / "v.avi")


def test_single_hand_free_camera_frames_the_hand():
    sc = MujocoScene.for_hand("amazinghand_right")
    try:
        r = SceneRenderer(sc, width=120, height=90)
    except RuntimeError as e:
        pytest.skip(f"offscreen rendering unavailable: {e}")
    img = r.render()
    # the free camera can be turned (the Allegro picture of scripts/sim_pictures.py looks from below the palm)
    r.free_camera.azimuth += 90.0
    turned = r.render()
    r.close()
    assert np.abs(turned.astype(int) - img.astype(int)).mean() > 2.0
    # the hand (dark palm, light fingers) occupies the middle of the picture, not just sky and floor
    centre = img[30:60, 40:80].astype(int)
    assert centre.std() > 15
    with pytest.raises(ValueError, match="camera"):
        SceneRenderer(sc, camera="nope")


def test_compose_frame_puts_the_arm_figure_beside_the_sim(scene_and_renderer):
    _, r = scene_and_renderer
    img = r.render()
    panel = ArmPanel(img.shape[0])
    arms = np.zeros((6, 3))
    a = compose_frame(img, arms, None, panel=panel)
    arms[4] = [0.0, -1.2, 0.0]  # left elbow bent forward
    b = compose_frame(img, arms, np.zeros((2, 16, 3)), panel=panel, label="t = 1 s")
    assert a.shape[0] == img.shape[0] and a.shape[1] > img.shape[1]
    np.testing.assert_array_equal(a[:, -img.shape[1]:], img)
    assert np.any(a[:, : a.shape[1] - img.shape[1]] != b[:, : b.shape[1] - img.shape[1]])  # the figure moved
    with pytest.raises(ValueError, match="RGB"):
        compose_frame(img[..., 0], arms)


def test_viewer_without_display_says_so(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="display"):
        launch_viewer(MujocoScene.for_hand("gripper_sts3215"))


def test_plot_tracking_writes_a_png(tmp_path):
    pytest.importorskip("matplotlib")
    from b2h_robot.sim.plots import plot_tracking

    sc = MujocoScene.for_hand("leap_right")
    prof = sc.hand("leap_right").profile
    for k in range(30):
        q = prof.rest_rad.copy()
        q[prof.joint_index("index_mcp")] = 0.5 * np.sin(k / 10)
        sc.step({"leap_right": np.clip(q, prof.lower_rad, prof.upper_rad)})
    p = plot_tracking(sc.hand("leap_right").log, tmp_path / "t.png", joints=["index_mcp", "thumb_ip"])
    assert p.stat().st_size > 5000
    with pytest.raises(ValueError, match="none of joints"):
        plot_tracking(sc.hand("leap_right").log, tmp_path / "x.png", joints=["nope"])
