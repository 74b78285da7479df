"""Offscreen rendering of a :class:`~b2h_robot.sim.scene.MujocoScene`: frames, PNG, MP4, the viewer.

Headless machines render through EGL: set ``MUJOCO_GL=egl`` before anything imports mujoco
(:func:`b2h_robot.sim._mj.mujoco` does it when it is the first).  MP4 files are written with imageio's
ffmpeg plugin (H.264, yuv420p).  :func:`compose_frame` puts a simulated frame beside a stick figure of the
input arms (and the predicted human hands), the picture the demo video shows.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.sim._mj import EXTRA_HINT, headless, mujoco, prefer_egl_when_headless, viewer
from b2h_robot.sim.scene import MujocoScene
from b2h_robot.skeleton.body import BODY_EDGES
from b2h_robot.skeleton.joints import FINGER_KEYPOINT_CHAINS

log = logging.getLogger(__name__)


def pick_camera(model: Any, camera: str | None) -> str | None:
    """The camera a scene is rendered from: ``camera`` (a ValueError naming the model's cameras when it has none of
    that name), else ``three_quarter`` or ``front`` when the model has one, else None (a free camera framing the
    hands)."""
    cams = [model.camera(i).name for i in range(model.ncam)]
    if camera is None:
        return next((c for c in ("three_quarter", "front") if c in cams), None)
    if camera not in cams:
        raise ValueError(f"camera={camera!r} not in the model; cameras: {cams}")
    return camera


class SceneRenderer:
    """Renders one camera of a scene to RGB arrays ``(height, width, 3) uint8``.

    ``camera``: a camera name in the model (the two-hand scene has ``front``, ``close``, ``three_quarter``,
    ``top``) or None for the default: ``three_quarter`` when the model has it, otherwise a free camera that
    frames the hands' sites from the front-above (the thumb side of a single hand).  ``shadows`` turns on
    the key light's shadow (nicer stills; several times slower on a machine without a GPU, so off by default).
    """

    def __init__(
        self,
        scene: MujocoScene,
        *,
        width: int = 640,
        height: int = 480,
        camera: str | None = None,
        shadows: bool = False,
    ):
        mj = mujoco()
        for n, v in (("width", width), ("height", height)):
            if not (isinstance(v, int) and 16 <= v <= 4096):
                raise ValueError(f"{n} must be an integer number of pixels in [16, 4096], got {v!r}")
        self.scene = scene
        m = scene.model
        for i in range(m.nlight):
            m.light_castshadow[i] = bool(shadows) and m.light(i).name == "key"
        if width > m.vis.global_.offwidth or height > m.vis.global_.offheight:
            m.vis.global_.offwidth = max(width, m.vis.global_.offwidth)
            m.vis.global_.offheight = max(height, m.vis.global_.offheight)
        prefer_egl_when_headless()
        try:
            self._r = mj.Renderer(m, height=height, width=width)
        except Exception as e:  # GL context creation failed
            raise RuntimeError(
                f"offscreen rendering failed ({e}); on a machine without a display set MUJOCO_GL=egl "
                "(or osmesa) before importing mujoco"
            ) from e
        camera = pick_camera(m, camera)
        self.camera_name = camera
        self._free = None if camera is not None else self._frame_sites()
        self.width, self.height = width, height

    def _frame_sites(self) -> Any:
        mj = mujoco()
        pts = [self.scene.data.site_xpos[i] for h in self.scene.hands for i in self.scene.hand(h).site_ids.values()]
        if not pts:  # a model without sites: frame the bodies
            pts = list(self.scene.data.xpos[1:])
        pts = np.array(pts)
        cam = mj.MjvCamera()
        cam.type = mj.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = (pts.min(0) + pts.max(0)) / 2
        cam.distance = max(0.25, 1.8 * float(np.max(pts.max(0) - pts.min(0))))
        cam.azimuth = 90.0  # looking along +Y: from the thumb side of a single palm-down hand
        cam.elevation = -25.0
        return cam

    @property
    def free_camera(self) -> Any:
        """The free camera (``mujoco.MjvCamera``) when no named camera is used, else None; its ``azimuth``,
        ``elevation`` (degrees) and ``distance`` (m) may be changed before :meth:`render`."""
        return self._free

    def render(self) -> np.ndarray:
        self._r.update_scene(self.scene.data, camera=self._free if self._free is not None else self.camera_name)
        return self._r.render().copy()

    def close(self) -> None:
        if getattr(self, "_r", None) is not None:
            self._r.close()
            self._r = None

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ====================================================================== files
def _imageio():
    try:
        import imageio.v2 as iio
    except ImportError as e:  # pragma: no cover
        raise ImportError(f"writing images and video needs imageio (+ imageio-ffmpeg): {EXTRA_HINT}") from e
    return iio


def save_png(path: str | Path, image: np.ndarray) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    _imageio().imwrite(p, np.asarray(image, dtype=np.uint8))
    return p


class VideoWriter:
    """MP4 (H.264) writer; frames are RGB uint8 arrays of one size (an odd width or height is scaled up to the next
    even size by imageio: H.264 in yuv420p needs even sizes)."""

    def __init__(self, path: str | Path, fps: float = 30.0):
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be positive, got {fps!r}")
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ValueError(f"video path must end in .mp4, got {str(self.path)!r}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = float(fps)
        self.frames = 0
        self._w = _imageio().get_writer(
            self.path, fps=self.fps, codec="libx264", quality=7, pixelformat="yuv420p", macro_block_size=2,
            output_params=["-preset", "veryfast"],  # half the encoder's CPU of the default preset, same size
        )

    def append(self, frame: np.ndarray) -> None:
        self._w.append_data(np.asarray(frame, dtype=np.uint8))
        self.frames += 1

    def close(self) -> None:
        if self._w is not None:
            self._w.close()
            self._w = None


def save_video_frame(video: str | Path, png: str | Path, at: float) -> Path:
    """Write the frame at ``at`` (share of the length, 0..1) of an MP4 file as a PNG; returns the PNG's path."""
    iio = _imageio()
    r = iio.get_reader(Path(video))
    try:
        n = r.count_frames()
        img = r.get_data(min(n - 1, max(0, int(at * n))))
    finally:
        r.close()
    return save_png(png, img)


def read_video(path: str | Path) -> tuple[np.ndarray, float]:
    """All frames ``(T, H, W, 3)`` and the fps of an MP4 file (for checks and tests)."""
    r = _imageio().get_reader(Path(path))
    try:
        fps = float(r.get_meta_data().get("fps", 0.0))
        frames = np.stack([f for f in r])
    finally:
        r.close()
    return frames, fps


# ====================================================================== interactive viewer
def viewer_camera(scene: MujocoScene) -> dict[str, Any]:
    """A free camera (lookat, distance, azimuth, elevation) that frames the robot as the model's ``front`` camera
    does (aimed at the model's ``<statistic center>``), or that frames every hand site when there is none."""
    m, d = scene.model, scene.data
    cams = [m.camera(i).name for i in range(m.ncam)]
    if "front" in cams:
        pos = np.array(d.cam_xpos[m.camera("front").id])
        center = np.array(m.stat.center)
        f = center - pos
        dist = float(np.linalg.norm(f))
        f /= dist
        return {
            "lookat": center,
            "distance": dist,
            "azimuth": float(np.degrees(np.arctan2(f[1], f[0]))),
            "elevation": float(np.degrees(np.arcsin(np.clip(f[2], -1.0, 1.0)))),
        }
    pts = np.array([d.site_xpos[i] for h in scene.hands for i in scene.hand(h).site_ids.values()] or d.xpos[1:])
    return {
        "lookat": (pts.min(0) + pts.max(0)) / 2,
        "distance": max(0.25, 1.8 * float(np.max(pts.max(0) - pts.min(0)))),
        "azimuth": 90.0,
        "elevation": -25.0,
    }


VIEWER_CLOSE_TIMEOUT_S = 5.0  # how long close() waits for the viewer's window thread to finish


class ViewerWindow:
    """MuJoCo's passive viewer on a scene, closed so that the process can exit safely.

    ``mujoco.viewer.launch_passive`` renders in a daemon thread and its handle's ``close()`` only asks that
    thread to stop: a process that exits right after (the node on SIGTERM or at ``--duration``) tears GLFW
    down while the thread still draws, and dies of a segmentation fault or an X ``GLXBadDrawable`` error
    (seen under Xvfb in 5 of 10 runs with mujoco 4.1).  :meth:`close` therefore waits for the threads the
    viewer started.
    """

    def __init__(self, handle: Any, threads: list[threading.Thread]):
        self.handle = handle
        self._threads = threads

    def lock(self) -> Any:
        return self.handle.lock()

    @property
    def cam(self) -> Any:
        return self.handle.cam

    def sync(self) -> None:
        self.handle.sync()

    def close(self, timeout_s: float = VIEWER_CLOSE_TIMEOUT_S) -> None:
        """Close the window and wait (up to ``timeout_s``) until the viewer's threads have finished."""
        self.handle.close()
        deadline = time.monotonic() + timeout_s
        for t in self._threads:
            t.join(max(0.0, deadline - time.monotonic()))
        alive = [t.name for t in self._threads if t.is_alive()]
        if alive:
            log.warning("mujoco viewer: its threads %s did not finish within %.1f s of close()", alive, timeout_s)


def launch_viewer(scene: MujocoScene) -> ViewerWindow:
    """Open MuJoCo's passive viewer on the scene, its camera framing the robot (:func:`viewer_camera`); call
    ``sync()`` after each step and ``close()`` at the end (it waits for the viewer's window thread).

    Raises RuntimeError with a clear message when there is no display.
    """
    if headless():
        raise RuntimeError(
            "no display (DISPLAY is not set): the interactive viewer needs one; render offscreen instead "
            "(mujoco:HAND?render=out.mp4)"
        )
    before = set(threading.enumerate())
    handle = viewer().launch_passive(scene.model, scene.data, show_left_ui=False, show_right_ui=False)
    window = ViewerWindow(handle, [t for t in threading.enumerate() if t not in before])
    frame_viewer(window, scene)
    window.sync()
    return window


def frame_viewer(window: ViewerWindow, scene: MujocoScene) -> None:
    """Point an open viewer's camera at the robot (:func:`viewer_camera`)."""
    mj = mujoco()
    cam = viewer_camera(scene)
    with window.lock():
        window.cam.type = mj.mjtCamera.mjCAMERA_FREE
        window.cam.lookat[:] = cam["lookat"]
        window.cam.distance = cam["distance"]
        window.cam.azimuth = cam["azimuth"]
        window.cam.elevation = cam["elevation"]


# ====================================================================== composed demo frames
class ArmPanel:
    """A matplotlib stick figure of the canonical arms (front view) and the predicted human hands.

    Reuses one figure across frames, so drawing a video costs a few milliseconds a frame.
    """

    _EDGES = BODY_EDGES
    _CHAINS = FINGER_KEYPOINT_CHAINS

    def __init__(self, height: int, width: int | None = None, title: str = "input arms + predicted hands"):
        try:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.collections import LineCollection
            from matplotlib.figure import Figure
        except ImportError as e:  # pragma: no cover
            raise ImportError(f"the stick-figure panel needs matplotlib: {EXTRA_HINT}") from e
        from b2h_robot.skeleton.body import BODY_POINTS

        self._idx = {n: i for i, n in enumerate(BODY_POINTS)}
        width = width or 2 * int(round(0.36 * height))  # even, so video frames need no padding
        dpi = 100
        self.fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.fig.suptitle(title, fontsize=10)
        colors = ("tab:blue", "tab:red")  # left, right
        self._views = []
        # front view (the viewer faces the body: the body's left, +X, on the right of the picture) and side
        # view from the body's right (forward, +Z, to the right of the picture)
        for k, (box, axes, name) in enumerate(
            (((0.02, 0.45, 0.96, 0.47), (0, 1), "front"), ((0.02, 0.0, 0.96, 0.43), (2, 1), "side (from the right)"))
        ):
            ax = self.fig.add_axes(box)
            ax.set_aspect("equal")
            ax.set_xlim(-0.62, 0.62) if k == 0 else ax.set_xlim(-0.3, 0.62)
            ax.set_ylim(-0.7, 0.42)
            ax.axis("off")
            ax.text(0.0, 1.0, name, transform=ax.transAxes, fontsize=8, color="0.4", va="top")
            # animated artists, one collection per kind: drawn over a cached background (titles, labels)
            # instead of redrawing the figure
            body = LineCollection([], colors="0.25", linewidths=3, capstyle="round", animated=True)
            ax.add_collection(body)
            joints = ax.plot([], [], "o", color="0.1", ms=4, animated=True)[0]
            fingers = [LineCollection([], colors=colors[s], linewidths=1.2, animated=True) for s in (0, 1)]
            for f in fingers:
                ax.add_collection(f)
            self._views.append((axes, body, joints, fingers))
        self._text = self.fig.text(0.02, 0.01, "", fontsize=8, color="0.3", animated=True)
        self._background = None

    def draw(self, arms_aa: np.ndarray, hands_aa: np.ndarray | None = None, label: str = "") -> np.ndarray:
        from b2h_robot.skeleton.body import body_and_hands_fk

        pts, hk = body_and_hands_fk(np.asarray(arms_aa, dtype=np.float64), hands_aa)
        edges = np.array([[self._idx[a], self._idx[b]] for a, b in self._EDGES])
        for (i, j), body, joints, fingers in self._views:
            body.set_segments(pts[edges][..., [i, j]])
            joints.set_data(pts[:, i], pts[:, j])
            for s in (0, 1):
                fingers[s].set_segments([] if hk is None else [hk[s, list(ch)][:, [i, j]] for ch in self._CHAINS])
        self._text.set_text(label)
        if self._background is None:
            self.canvas.draw()  # the static parts, once
            self._background = self.canvas.copy_from_bbox(self.fig.bbox)
        self.canvas.restore_region(self._background)
        for _, body, joints, fingers in self._views:
            for artist in (body, joints, *fingers):
                artist.axes.draw_artist(artist)
        self.fig.draw_artist(self._text)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


def compose_frame(
    sim_image: np.ndarray,
    arms_aa: np.ndarray,
    hands_aa: np.ndarray | None = None,
    *,
    label: str = "",
    panel: ArmPanel | None = None,
) -> np.ndarray:
    """The demo picture: the stick figure of the input arms (left) beside the simulated hands (right).

    ``sim_image`` is a rendered frame ``(H, W, 3)``; ``arms_aa`` (6, 3) and optional ``hands_aa``
    (2, 16, 3) are canonical axis-angles.  Pass the same ``panel`` (an :class:`ArmPanel` of height H) for
    every frame of a video to avoid rebuilding the figure.  The result is the panel's width wider than
    ``sim_image``: the mujoco sink renders its view that much narrower, so that its frames are the requested size.
    """
    img = np.asarray(sim_image, dtype=np.uint8)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"sim_image: expected (H, W, 3) RGB, got shape {img.shape}")
    panel = panel or ArmPanel(img.shape[0])
    left = panel.draw(arms_aa, hands_aa, label)
    if left.shape[0] != img.shape[0]:
        raise ValueError(f"panel height {left.shape[0]} != sim image height {img.shape[0]}")
    return np.hstack([left, img])


def inset_frame(
    sim_image: np.ndarray,
    arms_aa: np.ndarray,
    hands_aa: np.ndarray | None = None,
    *,
    label: str = "",
    panel: ArmPanel | None = None,
    margin_px: int = 12,
) -> np.ndarray:
    """The upper-body picture: the stick figure of the input arms as a framed inset in the top-left corner."""
    img = np.array(sim_image, dtype=np.uint8)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"sim_image: expected (H, W, 3) RGB, got shape {img.shape}")
    panel = panel or ArmPanel(max(120, int(0.42 * img.shape[0])))
    ins = panel.draw(arms_aa, hands_aa, label)
    h, w = ins.shape[:2]
    if h + 2 * margin_px > img.shape[0] or w + 2 * margin_px > img.shape[1]:
        raise ValueError(f"inset {w}x{h} does not fit in the {img.shape[1]}x{img.shape[0]} frame")
    y, x = margin_px, margin_px
    img[y - 2 : y + h + 2, x - 2 : x + w + 2] = (90, 90, 90)  # a thin frame around the inset
    img[y : y + h, x : x + w] = ins
    return img
