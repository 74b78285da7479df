"""The mujoco: sink writes frames of exactly the requested ``width`` x ``height``, for every scene.

A single-hand (or two_hands) video used to put the stick figure beside a simulated view that was itself
``width`` wide, so ``width=320&height=240`` gave a 492 x 240 video.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("mujoco", reason="the [sim] extra (mujoco) is not installed")

from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.formats.clip import Clip, save_clip  # noqa: E402


def _clip(tmp_path: Path) -> Path:
    t = np.arange(60) / 30.0
    arms = np.zeros((60, 6, 3))
    arms[:, 2, 2] = -1.0 + 0.3 * np.sin(t)
    return save_clip(Clip(fps=30.0, arms=arms, hands=np.zeros((60, 2, 16, 3))), tmp_path / "in.npz")


def _run_sink(tmp_path: Path, sink: str, capsys) -> None:
    rc = main(["run", "--source", f"replay:{_clip(tmp_path)}?speed=0", "--duration", "0.3", "--log-level", "error",
               "--sink", sink])  # fmt: skip
    assert rc == 0, capsys.readouterr().err


@pytest.mark.parametrize("scene,query", [
    ("leap_right", "width=320&height=240"),
    ("leap_right", "width=320&height=240&compose=0"),
    ("two_hands", "width=160&height=120"),
    ("amazinghand_left", "width=70&height=40"),  # the smallest frame with the stick figure beside the view
])  # fmt: skip
def test_video_and_png_frames_are_the_requested_width_and_height(tmp_path, capsys, scene, query):
    from PIL import Image

    from b2h_robot.sim.render import read_video

    video, frames = tmp_path / "out.mp4", tmp_path / "frames"
    _run_sink(tmp_path, f"mujoco:{scene}?render={video}&frames={frames}&{query}", capsys)
    params = dict(kv.split("=") for kv in query.split("&"))
    width_px, height_px = int(params["width"]), int(params["height"])
    images, _ = read_video(video)
    assert images.shape[1:] == (height_px, width_px, 3), f"{scene}?{query}: video frames {images.shape[1:]}"
    pngs = sorted(frames.glob("frame_*.png"))
    assert pngs and Image.open(pngs[0]).size == (width_px, height_px)


def test_the_stick_figure_is_drawn_inside_the_frame_left_of_the_simulated_view(tmp_path, capsys):
    from PIL import Image

    from b2h_robot.sinks.mujoco import beside_panel_width

    pngs = {}
    for compose in (0, 1):
        frames = tmp_path / f"frames_{compose}"
        _run_sink(tmp_path, f"mujoco:leap_right?frames={frames}&width=320&height=240&compose={compose}", capsys)
        pngs[compose] = np.asarray(Image.open(sorted(frames.glob("frame_*.png"))[0]).convert("RGB"))
    panel_px = beside_panel_width(320, 240)
    assert panel_px == 128  # 0.4 of the width: the panel's own 172 px for 240 px of height would not leave room
    assert not np.array_equal(pngs[1][:, :panel_px], pngs[0][:, :panel_px])  # the figure on the left
    assert len(np.unique(pngs[1][:, panel_px:].reshape(-1, 3), axis=0)) > 20  # the rendered hand on the right


def test_a_frame_too_small_for_the_stick_figure_beside_the_view_is_refused_at_start(tmp_path, capsys):
    from b2h_robot.sinks.mujoco import from_uri, smallest_beside_frame

    assert smallest_beside_frame() == (70, 40)
    for w, h in ((69, 40), (70, 39), (16, 16)):
        refusal = rf"width={w}&height={h} leave no room for the stick figure beside the simulated view: give at least "
        with pytest.raises(ValueError, match=refusal + "width=70&height=40, or compose=0"):
            from_uri(f"mujoco:leap_right?render={tmp_path / 'v.mp4'}&width={w}&height={h}")
    from_uri(f"mujoco:leap_right?render={tmp_path / 'v.mp4'}&width=16&height=16&compose=0")
    from_uri("mujoco:two_hands?width=16&height=16")  # nothing rendered: no figure to fit
    video = tmp_path / "small.mp4"
    rc = main(["run", "--source", f"replay:{_clip(tmp_path)}?speed=0", "--duration", "0.3", "--log-level", "error",
               "--sink", f"mujoco:leap_right?render={video}&width=60&height=240"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "width=60&height=240 leave no room for the stick figure" in err, err
    assert not video.exists()
