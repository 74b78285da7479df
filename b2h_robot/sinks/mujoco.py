"""MuJoCo sink: ``mujoco:SCENE[?render=PATH.mp4&fps=30&width=640&height=480&substeps=N&rate=60&...]``.

``SCENE`` is

* ``upper_body`` (with ``hand=leap`` (default), ``amazinghand``, ``gripper``, ``allegro`` or ``shadow``): the
  upper-body robot of ``sim/upper_body_<hand>.xml``.  Its 18 arm joints follow the frame's input arms and
  predicted wrists (:class:`b2h_robot.sim.upper_body.ArmRetarget`, clamped to the joint ranges), its hands
  follow ``NodeFrame.robot[<profile>]`` (``leap_left`` / ``leap_right``, ..., ``allegro_left`` /
  ``allegro_right``, ``shadow_left`` / ``shadow_right``; the gripper on the right wrist only);
* ``two_hands`` (``sim/scene_two_hands.xml``: both LEAP hands in front of a fixed torso);
* a hand profile name (``leap_right``, ``amazinghand_left``, ``gripper_sts3215``, ``allegro_right``,
  ``allegro_left``, ``shadow_right``, ``shadow_left``: the profile's ``sim.mjcf`` in ``sim/``; with
  ``menagerie=1`` its Menagerie model), or a profile file's path (``mujoco:/path/my_hand.toml``, the path as
  given, its leading ``/`` kept: its ``sim.mjcf``, a model in ``sim/``, driven under its ``hand.name``).

:attr:`MujocoSink.hands` lists every profile the sink consumes; :attr:`MujocoSink.hand` is that profile for a
one-hand sink and None otherwise (the node builds one retargeting pipeline, safety stage included, per name
in ``hands``).

Each :meth:`~MujocoSink.write` advances the simulation by exactly one node tick (lockstep: ``substeps``
physics steps of ``1 / (rate * substeps)`` seconds) with the frame's commands as position targets, and
records the simulated joint angles against the commands; :meth:`~MujocoSink.metrics` reports the tracking
error.  Options:

==============  ==========================================================================================
``render``      MP4 file to write (offscreen, ``MUJOCO_GL=egl`` on headless machines)
``frames``      folder to write every rendered frame to as PNG (``frame_000000.png``, ...)
``fps``         video frame rate (default 30, or the tick rate if lower; the sim is sampled every ``rate / fps``
                ticks, so an fps above the tick rate is refused: the video would play faster than real time)
``width``       ``height``: size in pixels of the frames written (video and PNGs), for every scene and with or
                without ``compose`` (default 640 x 480).  The stick figure is drawn inside that frame: for
                upper_body an inset scaled to fit (a frame under 52 x 64 is refused unless ``compose=0``), for the
                other scenes a strip on the left as tall as the frame and at most 0.4 of its width, the simulated
                view taking the rest (a frame under 70 x 40 is refused unless ``compose=0``)
``hand``        upper_body only: the hands at the wrists, ``leap`` (default), ``amazinghand``, ``gripper``,
                ``allegro``, ``shadow``
``camera``      a camera of the model (upper_body: ``front`` (default), ``straight``, ``hands``; two_hands:
                ``three_quarter`` (default), ``front``, ``close``, ``top``)
``compose``     1 (default) adds the stick figure of the input arms and predicted hands: left of the
                simulated hands, or as an inset in the top-left corner for upper_body; 0 = sim only (the
                simulated view is then the whole ``width`` x ``height`` frame)
``shadows``     1 renders the key light's shadows (slower offscreen); default 0
``substeps``    physics steps per node tick (default: enough for steps of at most 2 ms)
``rate``        node tick rate in Hz (default: the node's, set through :meth:`~MujocoSink.set_rate`; 60 standalone)
``viewer``      1 opens MuJoCo's interactive viewer, its camera framing the robot (needs a display: without
                one the sink refuses at start with one line saying what to do instead)
``menagerie``   1 loads the hand's MuJoCo Menagerie model from a local copy (``MENAGERIE_ROOT``)
==============  ==========================================================================================
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from b2h_robot.common.paths import check_output_path
from b2h_robot.common.uri import UriError, parse_uri
from b2h_robot.sinks.base import NodeFrame, Sink

if TYPE_CHECKING:
    from b2h_robot.profiles import HandProfile

SCHEME = "mujoco"
#: query parameters: type, default (None = the sink's own), accepted range
URI_PARAMS: dict[str, tuple] = {
    "render": (str, None),
    "frames": (str, None),
    "fps": (float, None, (1.0, 240.0)),
    "width": (int, None, (16, 4096)),
    "height": (int, None, (16, 4096)),
    "camera": (str, None),
    "compose": (bool, None),
    "substeps": (int, None, (1, 1000)),
    "rate": (float, None, (1.0, 2000.0)),
    "viewer": (bool, None),
    "menagerie": (bool, None),
    "hand": (str, None),  # mujoco:upper_body only: the robot hand on the arms
    "shadows": (bool, None),
}
VIEWER_FRAMING_S = 1.0  # the viewer's camera is held on the robot this long after it opens
INSET_HEIGHT_FRACTION = 0.5  # the stick-figure inset of the upper-body video, as a share of the frame height
INSET_HEIGHT_PX = 120  # ... but at least this tall when the frame has room for it
INSET_MIN_HEIGHT_PX = 40  # the smallest inset drawn: a frame with no room for it is refused (or compose=0)
INSET_MARGIN_PX = 12  # the inset's distance from the frame's edges (sim.render.inset_frame's margin)
DEFAULT_FPS = 30.0
BESIDE_PANEL_MAX_WIDTH_FRACTION = 0.4  # the stick figure beside the simulated view: at most this share of the width
BESIDE_PANEL_MIN_HEIGHT_PX = INSET_MIN_HEIGHT_PX  # the smallest stick figure drawn beside the simulated view ...
SIM_VIEW_MIN_WIDTH_PX = 16  # ... and the narrowest simulated view next to it (SceneRenderer's smallest)


def _inset_width(h: int) -> int:
    return 2 * int(round(0.36 * h))  # sim.render.ArmPanel's width for a height h


BESIDE_PANEL_MIN_WIDTH_PX = _inset_width(BESIDE_PANEL_MIN_HEIGHT_PX)


def beside_panel_width(width: int, height: int) -> int | None:
    """The width of the stick figure drawn beside the simulated view (single hands, two_hands) in a ``width`` x
    ``height`` frame: as tall as the frame, its own width for that height (:class:`~b2h_robot.sim.render.ArmPanel`)
    but at most :data:`BESIDE_PANEL_MAX_WIDTH_FRACTION` of the frame's width (even); the simulated view gets the
    rest, so the composed frame is ``width`` x ``height``.  None when the frame has no room for a panel of at least
    :data:`BESIDE_PANEL_MIN_WIDTH_PX` x :data:`BESIDE_PANEL_MIN_HEIGHT_PX` and a view of
    :data:`SIM_VIEW_MIN_WIDTH_PX`."""
    cap_px = 2 * (int(BESIDE_PANEL_MAX_WIDTH_FRACTION * width + 1e-9) // 2)
    panel_px = min(_inset_width(height), cap_px)
    if height < BESIDE_PANEL_MIN_HEIGHT_PX or panel_px < BESIDE_PANEL_MIN_WIDTH_PX:
        return None
    if width - panel_px < SIM_VIEW_MIN_WIDTH_PX:
        return None
    return panel_px


def smallest_beside_frame() -> tuple[int, int]:
    """The smallest ``(width, height)`` a single-hand or two_hands video with the stick figure beside it can have."""
    w = SIM_VIEW_MIN_WIDTH_PX
    while beside_panel_width(w, BESIDE_PANEL_MIN_HEIGHT_PX) is None:
        w += 1
    return w, BESIDE_PANEL_MIN_HEIGHT_PX


def inset_height(width: int, height: int) -> int | None:
    """The height of the upper-body video's stick-figure inset in a ``width`` x ``height`` frame: half the frame's
    height, at least :data:`INSET_HEIGHT_PX`, scaled down to fit inside the frame with its margins; None when no
    inset of at least :data:`INSET_MIN_HEIGHT_PX` fits."""
    room_h, room_w = height - 2 * INSET_MARGIN_PX, width - 2 * INSET_MARGIN_PX
    h = min(max(INSET_HEIGHT_PX, int(round(INSET_HEIGHT_FRACTION * height))), room_h)
    while h >= INSET_MIN_HEIGHT_PX and _inset_width(h) > room_w:
        h -= 1
    return h if h >= INSET_MIN_HEIGHT_PX else None


def smallest_inset_frame() -> tuple[int, int]:
    """The smallest ``(width, height)`` an upper-body video with the stick-figure inset can have."""
    h = INSET_MIN_HEIGHT_PX
    return _inset_width(h) + 2 * INSET_MARGIN_PX, h + 2 * INSET_MARGIN_PX


class NoDisplayError(ValueError):
    """``viewer=1`` on a machine without a display."""


def no_display_message(sink_name: str) -> str:
    """One line for ``viewer=1`` without a display: what to run instead (``sink_name`` like ``mujoco:two_hands``)."""
    video = f"{sink_name}{'&' if '?' in sink_name else '?'}render=robot.mp4"
    return (
        "mujoco sink: viewer=1 needs a display and this machine has none (DISPLAY is not set): run it on a desktop "
        f"or under a virtual display (xvfb-run), or drop viewer=1 and write a video instead: --sink '{video}' "
        "(docs/sim.md)"
    )


class MujocoSink(Sink):
    """Drives simulated robot hands with the node's commands; optional video, PNG frames and viewer."""

    def __init__(
        self,
        hand: str | HandProfile,
        *,
        render: str | Path | None = None,
        frames: str | Path | None = None,
        fps: float | None = None,
        width: int = 640,
        height: int = 480,
        camera: str | None = None,
        compose: bool = True,
        substeps: int | None = None,
        rate_hz: float | None = None,
        viewer: bool = False,
        menagerie: bool = False,
        upper_hand: str = "leap",
        shadows: bool = False,
    ):
        from b2h_robot.profiles import HandProfile
        from b2h_robot.sim.scene import TWO_HAND_PROFILES, TWO_HANDS, UPPER_BODY
        from b2h_robot.sim.upper_body_xml import UPPER_BODY_HANDS

        #: the profile loaded from a file path (the node retargets this one, not one of that name in hw/)
        self.hand_profiles: dict[str, HandProfile] = {}
        if isinstance(hand, HandProfile):
            if hand.name in (TWO_HANDS, UPPER_BODY):
                raise ValueError(f"mujoco sink: {hand.source_path}: a hand profile may not be named {hand.name!r} "
                                 "(a scene's name)")  # fmt: skip
            self.hand_profiles = {hand.name: hand}
            hand = hand.name
        if not hand:
            raise ValueError("mujoco sink: no hand given; use mujoco:upper_body, mujoco:two_hands or mujoco:<profile>")
        self.scene_name = hand
        self.upper_hand = upper_hand
        if hand == UPPER_BODY:
            if upper_hand not in UPPER_BODY_HANDS:
                raise ValueError(f"mujoco sink: option hand={upper_hand!r}: expected one of {sorted(UPPER_BODY_HANDS)}")
            self.hands: tuple[str, ...] = tuple(h for h in UPPER_BODY_HANDS[upper_hand] if h is not None)
            self.name = f"mujoco:{hand}?hand={upper_hand}"
        else:
            self.hands = TWO_HAND_PROFILES if hand == TWO_HANDS else (hand,)
            self.name = f"mujoco:{hand}"
        self.hand = self.hands[0] if hand not in (TWO_HANDS, UPPER_BODY) else None
        if render is not None and Path(render).suffix.lower() != ".mp4":
            raise ValueError(f"mujoco sink: option render={str(render)!r}: expected a path ending in .mp4")
        if hand in (TWO_HANDS, UPPER_BODY) and menagerie:
            raise ValueError(f"mujoco sink: menagerie=1 applies to single hands, not {hand}")
        if viewer:
            from b2h_robot.sim._mj import headless, prepare_for_viewer

            if headless():
                raise NoDisplayError(no_display_message(self.name))
            prepare_for_viewer()
        self.render_path = Path(render) if render is not None else None
        self.frames_dir = Path(frames) if frames is not None else None
        self._fps_given = fps is not None  # an explicit fps may not exceed the tick rate; the default follows it
        self.fps = DEFAULT_FPS if fps is None else float(fps)
        self.width, self.height, self.camera = int(width), int(height), camera
        self.compose, self.substeps = bool(compose), substeps
        self._rate_given = rate_hz is not None  # an explicit rate must agree with the node's (set_rate)
        self.rate_hz = 60.0 if rate_hz is None else float(rate_hz)
        self._renders = self.render_path is not None or self.frames_dir is not None
        self._inset_h: int | None = None  # upper_body: the stick figure as an inset inside the frame
        self._beside_w: int | None = None  # other scenes: the stick figure's strip left of the simulated view
        if self._renders and self.compose and hand == UPPER_BODY:
            self._inset_h = inset_height(self.width, self.height)
            if self._inset_h is None:
                w, h = smallest_inset_frame()
                raise ValueError(f"{self.name}: options width={self.width}&height={self.height} leave no room for the "
                                 f"stick-figure inset: give at least width={w}&height={h}, or compose=0")  # fmt: skip
        elif self._renders and self.compose:
            self._beside_w = beside_panel_width(self.width, self.height)
            if self._beside_w is None:
                w, h = smallest_beside_frame()
                raise ValueError(f"{self.name}: options width={self.width}&height={self.height} leave no room for the "
                                 f"stick figure beside the simulated view: give at least width={w}&height={h}, or "
                                 "compose=0")  # fmt: skip
        if self._rate_given:
            self._check_fps(self.rate_hz, "option rate")
        self.use_viewer, self.menagerie, self.shadows = bool(viewer), bool(menagerie), bool(shadows)
        self.scene = None
        self._arm_retarget = None
        self._viewer_framing_until = 0.0
        self._renderer = self._writer = self._panel = self._viewer = None
        self._targets: dict[str, np.ndarray] = {}
        self._last_video_k = -1
        self._last_t: float | None = None
        self._n = {"frames": 0, "rendered": 0, "png": 0, "missing_commands": 0, "dt_mismatch": 0}
        self._step_s: list[float] = []
        self._render_s: list[float] = []
        self._closed = False
        self.last_image: np.ndarray | None = None

    # ------------------------------------------------------------------ lifecycle
    def _check_fps(self, rate_hz: float, what: str) -> None:
        """A video frame is rendered at most once a tick: an ``fps`` above the tick rate would give a video that
        plays faster than real time, so it is refused; the default (30) follows a slower rate."""
        if not self._renders:
            return
        if self._fps_given and self.fps > rate_hz:
            raise ValueError(f"{self.name}: option fps={self.fps:g} is above the {what} of {rate_hz:g} Hz (one "
                             f"video frame a tick at most: the video would play faster than real time); give "
                             f"fps <= {rate_hz:g}, or a higher rate")  # fmt: skip
        if not self._fps_given:
            self.fps = min(DEFAULT_FPS, rate_hz)

    def set_rate(self, rate_hz: float) -> None:
        """The node's tick rate: one write advances the sim by ``1 / rate_hz`` s (the node calls this before open)."""
        r = float(rate_hz)
        if not (math.isfinite(r) and r > 0):
            raise ValueError(f"{self.name}: set_rate(rate_hz={rate_hz!r}): must be a positive number of Hz")
        if self._rate_given and r != self.rate_hz:
            raise ValueError(f"{self.name}: option rate={self.rate_hz:g} disagrees with the node rate {r:g} Hz; "
                             "drop the option (the sim follows the node) or set node.rate_hz to match")  # fmt: skip
        if self.scene is not None and r != self.rate_hz:
            raise RuntimeError(f"{self.name}: set_rate({r:g}) after open() (the sim runs at {self.rate_hz:g} Hz)")
        self._check_fps(r, "node's tick rate")
        self.rate_hz = r

    def output_paths(self) -> list[tuple[str, Path]]:
        """The video file and the PNG folder this sink writes, ``(what, path)``: checked against the run's inputs and
        other outputs."""
        out = []
        if self.render_path is not None:
            out.append((f"{self.name}: option render", self.render_path))
        if self.frames_dir is not None:
            out.append((f"{self.name}: option frames", self.frames_dir))
        return out

    def open(self) -> None:
        if self.scene is not None:
            return
        self._check_fps(self.rate_hz, "tick rate")  # standalone, without set_rate: the rate option or 60 Hz
        if self.render_path is not None:  # refused before the scene and the renderer are built, not at the end
            check_output_path(self.render_path, f"{self.name}: option render")
        from b2h_robot.sim.scene import TWO_HANDS, UPPER_BODY, MujocoScene

        dt = 1.0 / self.rate_hz
        if self.scene_name == UPPER_BODY:
            from b2h_robot.sim.upper_body import ArmRetarget

            self.scene = MujocoScene.upper_body(self.upper_hand, dt_s=dt, substeps=self.substeps)
            self._arm_retarget = ArmRetarget()
        elif self.scene_name == TWO_HANDS:
            self.scene = MujocoScene.two_hands(dt_s=dt, substeps=self.substeps)
        else:
            self.scene = MujocoScene.for_hand(
                self.hand_profiles.get(self.scene_name, self.scene_name), dt_s=dt, substeps=self.substeps,
                menagerie=self.menagerie,
            )
        if self.camera is not None:  # a wrong name is refused whether or not anything is rendered
            from b2h_robot.sim.render import pick_camera

            try:
                pick_camera(self.scene.model, self.camera)
            except ValueError as e:
                raise ValueError(f"{self.name}: option {e}") from None
        if self.render_path is not None or self.frames_dir is not None:
            from b2h_robot.sim.render import ArmPanel, SceneRenderer, VideoWriter

            # the written frame is width x height: the stick figure beside the simulated view takes its strip
            # out of the width (beside_panel_width); upper_body's inset is drawn inside the view (inset_height)
            sim_width_px = self.width - (self._beside_w or 0)
            self._renderer = SceneRenderer(
                self.scene, width=sim_width_px, height=self.height, camera=self.camera, shadows=self.shadows
            )
            if self._inset_h is not None:
                self._panel = ArmPanel(self._inset_h)
            elif self._beside_w is not None:
                self._panel = ArmPanel(self.height, self._beside_w)
            if self.render_path is not None:
                self._writer = VideoWriter(self.render_path, fps=self.fps)
            if self.frames_dir is not None:
                self.frames_dir.mkdir(parents=True, exist_ok=True)
        if self.use_viewer:
            from b2h_robot.sim.render import launch_viewer

            self._viewer = launch_viewer(self.scene)
            self._viewer_framing_until = time.monotonic() + VIEWER_FRAMING_S

    def write(self, frame: NodeFrame) -> None:
        if self._closed:
            raise RuntimeError(f"{self.name}: write() after close()")
        if self.scene is None:
            self.open()
        sc = self.scene
        targets = {}
        for h in self.hands:
            cmd = frame.robot.get(h)
            if cmd is None:
                self._n["missing_commands"] += 1
                continue
            prof = sc.hand(h).profile
            if tuple(cmd.joint_names) != prof.joint_names:
                raise ValueError(
                    f"{self.name}: command for {h!r} has joints {tuple(cmd.joint_names)}; "
                    f"the profile has {prof.joint_names}"
                )
            targets[h] = np.asarray(cmd.q_rad, dtype=np.float64)
        self._targets.update(targets)
        if self._last_t is not None and abs((frame.t_s - self._last_t) - sc.dt_s) > 0.5 * sc.dt_s:
            self._n["dt_mismatch"] += 1
        self._last_t = frame.t_s
        arms = None
        if self._arm_retarget is not None:
            arms = self._arm_retarget(frame.arms_aa, np.asarray(frame.hands_aa)[:, 0])
            if self._n["frames"] == 0:  # start where the input starts, not in the T-pose
                sc.set_arm_pose(arms)
        t0 = time.perf_counter()
        sc.step(targets, t_s=frame.t_s, arms_rad=arms)
        self._step_s.append(time.perf_counter() - t0)
        self._n["frames"] += 1
        if self._viewer is not None:
            if time.monotonic() < self._viewer_framing_until:
                # the viewer's render thread sets its own camera once it has loaded the model: keep ours meanwhile
                from b2h_robot.sim.render import frame_viewer

                frame_viewer(self._viewer, self.scene)
            self._viewer.sync()
        # one video frame per 1/fps of simulated time: the tick that starts in a new frame interval renders
        # it (after stepping), so N ticks at rate R give N * fps / R frames
        k = int(np.floor((sc.time_s - sc.dt_s) * self.fps + 1e-6))
        if self._renderer is not None and k > self._last_video_k:
            self._last_video_k = k
            self._render(frame)

    def _render(self, frame: NodeFrame) -> None:
        from b2h_robot.sim.render import compose_frame, inset_frame, save_png

        t0 = time.perf_counter()
        img = self._renderer.render()
        if self._panel is not None:
            label = f"t = {frame.t_s:6.2f} s  {frame.status}"
            if self._inset_h is not None:
                img = inset_frame(img, frame.arms_aa, frame.hands_aa, label=label, panel=self._panel,
                                  margin_px=INSET_MARGIN_PX)
            else:
                img = compose_frame(img, frame.arms_aa, frame.hands_aa, label=label, panel=self._panel)
        self.last_image = img
        if self._writer is not None:
            self._writer.append(img)
        if self.frames_dir is not None:
            save_png(self.frames_dir / f"frame_{self._n['rendered']:06d}.png", img)
            self._n["png"] += 1
        self._n["rendered"] += 1
        self._render_s.append(time.perf_counter() - t0)

    def go_rest(self) -> None:
        """Set every hand's target to its profile rest pose (the sim moves there on the next ticks)."""
        if self.scene is None:
            return
        for h in self.hands:
            prof = self.scene.hand(h).profile
            self._targets[h] = prof.rest_rad.copy()
            self.scene.data.ctrl[self.scene.hand(h).actuator_ids] = prof.rest_rad

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for obj in (self._writer, self._renderer, self._viewer):
            if obj is not None:
                obj.close()
        self._writer = self._renderer = self._viewer = None

    # ------------------------------------------------------------------ reporting
    def tracking(self, hand: str | None = None):
        """:class:`~b2h_robot.sim.scene.JointTracking` of one hand (default: the first)."""
        if self.scene is None:
            raise RuntimeError(f"{self.name}: nothing simulated yet")
        return self.scene.tracking(hand or self.hands[0])

    def logs(self) -> dict[str, Any]:
        """The commanded-vs-simulated records per hand (:class:`~b2h_robot.sim.scene.TrackingLog`)."""
        if self.scene is None:
            return {}
        return {h: self.scene.hand(h).log for h in self.hands}

    def metrics(self) -> dict[str, Any]:
        def ms(v: list[float]) -> dict[str, float]:
            if not v:
                return {"mean_ms": 0.0, "max_ms": 0.0}
            return {"mean_ms": round(1e3 * float(np.mean(v)), 3), "max_ms": round(1e3 * float(np.max(v)), 3)}

        out: dict[str, Any] = {"sink": self.name, "hands": list(self.hands), **self._n}
        out["step"] = ms(self._step_s)
        out["render"] = ms(self._render_s)
        if self.render_path is not None:
            out["video"] = str(self.render_path)
        if self.scene is not None:
            out.update({k: v for k, v in self.scene.metrics().items() if k != "ticks"})
        return out


def from_uri(uri: str) -> MujocoSink:
    """Build a :class:`MujocoSink` from ``mujoco:HAND[?key=value&...]`` (see the module docstring)."""
    parsed = parse_uri(uri, SCHEME, URI_PARAMS)
    hand = parsed.rest.strip("/")
    if not hand:
        raise UriError(f"{uri}: the URI names no hand; e.g. mujoco:leap_right or mujoco:two_hands")
    names = {"rate": "rate_hz", "hand": "upper_hand"}
    kw: dict[str, Any] = {names.get(k, k): v for k, v in parsed.params.items() if v is not None}
    if "upper_hand" in kw and hand != "upper_body":
        raise UriError(f"{uri}: parameter 'hand' applies to mujoco:upper_body only")
    if hand not in ("two_hands", "upper_body"):
        from b2h_robot.profiles import load_hand_profile

        if "/" in hand or hand.endswith(".toml"):  # a profile file: the path as given (mujoco:/abs/x.toml keeps its /)
            return MujocoSink(load_hand_profile(parsed.rest), **kw)
        load_hand_profile(hand)  # a clear error now for an unknown profile name
    return MujocoSink(hand, **kw)
