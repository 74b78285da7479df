"""Windowed streaming inference (docs/node.md, "Streaming semantics"): arm frames in, one hand pose per tick out.

Pipeline, all on the node clock (monotonic seconds):

1. **Clock mapping.** A frame's sender timestamp ``t_s`` is mapped onto the node clock with an
   offset tracked as the smallest observed ``arrival - t_s`` (slowly relaxed to follow drift).  A
   frame that arrives more than ``clock_resync_s`` later than that offset predicts is a sender clock
   jump (a restarted sender): the offset is reset and the event counted (``clock_resets``).
2. **Admission.** Within one clock epoch, a frame whose sender time is not after the previous
   frame's is rejected (``duplicate`` if equal, else ``out_of_order``); non-finite or misshapen
   arms are rejected (``non_finite``, ``bad_shape``).  A hole longer than ``gap_s`` is bridged by
   interpolation (``gaps_bridged``); one longer than ``max_gap_s`` restarts the history
   (``gaps_reset``), with a new warm-up.
3. **History and resampling.** Accepted frames go into a bounded ring of quaternions.  Each
   inference resamples the newest ``window_frames`` at the model's fps, ending exactly at the
   newest frame, with slerp between neighbouring samples; times before the first sample repeat the
   first frame (the **warm-up** while fewer than ``window_frames`` frames' worth of history exist).
4. **Inference** every ``infer_every_ticks`` ticks with new input (default: the ticks of one model
   frame, so one window per 1/fps of time: 2 at 60 Hz), *after* the tick's pose has been
   emitted (:meth:`StreamingInference.infer_if_due`), so the model's run time is never between a
   datagram and its command.  The hand pose for time t is emitted once frame t + L
   (``lookahead_frames``) has arrived: a tick emits the pose at ``t_newest - L / fps``, read by
   interpolation from the newest window (computed up to one inference interval earlier; a pose past
   a window's end holds its last frame), so L = 0 is causal.  Only the frames a tick can read
   (``W - 2 - L`` to the window's end) leave the network, as quaternions (``HandGenerator.predict_window_quat``).
   With ``speculate`` (``"auto"`` by default: on when the generator runs a batch of windows and k is one
   model frame) each network call also computes the next window, one model frame ahead (both windows'
   newest arm frame extrapolated, :func:`speculative_pair`), which is taken as computed when it falls due:
   one call per two windows (docs/node.md, "Speculative windows").
5. **Blending.** Each new window fades in over ``blend_ticks`` ticks (default max(2, k), and
   :data:`SPECULATIVE_BLEND` times that with speculation; slerp from the pose the previous windows give to
   the new window's pose at the same time), so the output never jumps.
6. **Stall and resume.** With no accepted input for ``stall_timeout_s`` the hands ease to the rest
   pose over ``ease_s`` (smoothstep) and the arms hold; when input returns they ease back.  So do they while
   the model fails every window for longer than ``stall_timeout_s`` (``model_stalls``).
7. **Out-of-distribution prior** (``ood_prior``, on by default; needs ``b2h.ood`` in the model, see
   :mod:`b2h_robot.model.ood`): each inference window also yields its unfamiliarity in [0, 1]; the
   node follows it with a first-order filter (time constant ``ood_smooth_s``) and slerps the live
   hands toward the rest pose by the filtered value, so the easing never jumps.  Until a window with
   half a window of real input has been judged the value is 1 (unsure: at rest).  Reported per tick
   (:attr:`StreamOutput.unfamiliarity`) and summarised by :meth:`StreamingInference.ood_summary`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import queue
import threading
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from b2h_robot.model.ood import EASED_THRESHOLD, note_prior_off
from b2h_robot.node.log import log_event
from b2h_robot.node.metrics import NodeMetrics, OodTally, ood_prior_status
from b2h_robot.node.profile import LOOP_THREAD, WORKER_THREAD, StageProfile
from b2h_robot.skeleton.anatomy import named_shape
from b2h_robot.skeleton.joints import N_ARM, N_HAND
from b2h_robot.skeleton.rotations import (
    aa_to_quat,
    finite_aa_to_quats_floats,
    unit_quat_slerp,
    unit_quat_to_aa,
    unit_quats_slerp_floats,
    unit_quats_to_aa_floats,
)
from b2h_robot.sources.base import ArmFrame

_isfinite = math.isfinite

__all__ = ["StreamConfig", "StreamingInference", "StreamOutput", "ArmHistory", "HandWindow", "rest_hands"]


class Generator(Protocol):  # what the stream needs of b2h_robot.model.HandGenerator
    window_frames: int
    fps: float

    def predict_window_quat(
        self, arms_aa: np.ndarray, frames: slice, *, ood_from: int | None = None, account=None, quats: bool = False
    ) -> tuple[np.ndarray, float | None]: ...

    def predict_windows_quat(
        self, arms_q: np.ndarray, frames: slice, *, ood_from=None, account=None
    ) -> tuple[np.ndarray, list | None]: ...  # only with [stream] speculate


#: the generator's window (the shipped model's; a model file states its own)
MODEL_WINDOW_FRAMES = 64

#: the automatic fade-in with speculative windows, in units of the plain one (max(2, k) ticks): each window's
#: extrapolated newest arm frame makes its jump a little larger, and a fade over 2.2 ticks instead of 2 at 60 Hz
#: (weights 0.45, 0.91, 1 instead of 0.5, 1) brings the streamed jerk back to the plain windows' for the shipped
#: model (docs/node.md, "Speculative windows"; 1.025 for the default of 2026-12-17, 1.05 for that of 2026-12-24)
SPECULATIVE_BLEND = 1.1

#: the most arm samples ``[stream] history_samples`` may hold: a minute at 1 kHz (12 MB at 200 bytes a sample).
#: The ring fills up to its size before it drops the samples older than the window + 1 s (about 3 s), so a size
#: beyond that at the input's rate only costs memory
MAX_HISTORY_SAMPLES = 60_000

#: after a model's first failing window is logged, further failures are counted in one warning at most this often
MODEL_ERROR_LOG_EVERY_S = 5.0


#: The most ticks between two windows (``infer_every_ticks``): a window every 2 s at 60 Hz.
MAX_INFER_EVERY_TICKS = 120


@dataclass
class StreamConfig:
    lookahead_frames: int = 4
    infer_every_ticks: int = 0  # 0 = auto: one window per model frame of time (2 at 60 Hz)
    blend_ticks: float = 0  # 0 = auto: max(2, infer_every_ticks), SPECULATIVE_BLEND times that with speculation
    stall_timeout_s: float = 0.25
    ease_s: float = 0.5
    gap_s: float = 0.1
    max_gap_s: float = 0.5
    rest_shape: str = "relaxed"
    clock_resync_s: float = 1.0
    history_samples: int = 4096
    ood_prior: bool = True  # ease toward the rest pose as the input leaves the training distribution
    ood_smooth_s: float = 0.5  # time constant of the filter on the per-window unfamiliarity
    # the window the model runs at (frames); 0 = the model's streaming window (its metadata's
    # b2h.stream_window_frames, else its full window): HandGenerator.with_window
    window_frames: int = 0
    # every other window computed one model frame ahead, in the same network call as the window before it
    # (its newest arm frame extrapolated): one call per two windows (docs/node.md, "Speculative windows");
    # "auto" = on when the generator runs a batch of windows and infer_every_ticks is one model frame
    speculate: bool | str = "auto"

    def validate(self, window_frames: int = MODEL_WINDOW_FRAMES) -> None:
        def bad(field: str, msg: str) -> ValueError:
            return ValueError(f"stream.{field} {msg}, got {getattr(self, field)!r}")

        if not isinstance(self.lookahead_frames, int) or not 0 <= self.lookahead_frames < window_frames:
            raise bad("lookahead_frames", f"must be an integer in [0, {window_frames - 1}] (below the model's "
                                          "streaming window, checked again against it when the node starts)")
        k = self.infer_every_ticks
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k <= MAX_INFER_EVERY_TICKS:
            raise bad("infer_every_ticks", f"must be an integer from 1 to {MAX_INFER_EVERY_TICKS} (0 = auto; "
                                           f"{MAX_INFER_EVERY_TICKS} is a window every 2 s at 60 Hz: beyond, the "
                                           "hands would hold still for seconds)")  # fmt: skip
        b = self.blend_ticks
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not math.isfinite(b) or not (b == 0 or b >= 1):
            raise bad("blend_ticks", "must be a number of ticks >= 1 (1 = no blending; 0 = auto)")
        if not isinstance(self.ood_prior, bool):
            raise bad("ood_prior", "must be true or false")
        if not isinstance(self.speculate, bool) and self.speculate != "auto":
            raise bad("speculate", 'must be true, false or "auto"')
        for f in ("stall_timeout_s", "ease_s", "gap_s", "max_gap_s", "clock_resync_s", "ood_smooth_s"):
            v = getattr(self, f)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise bad(f, "must be a positive number of seconds")
        if self.max_gap_s < self.gap_s:
            raise bad("max_gap_s", f"must be >= gap_s ({self.gap_s})")
        hs = self.history_samples
        if isinstance(hs, bool) or not isinstance(hs, int) or not 2 * window_frames <= hs <= MAX_HISTORY_SAMPLES:
            raise bad("history_samples", f"must be an integer in [{2 * window_frames}, {MAX_HISTORY_SAMPLES}] "
                                         "(arm samples; a minute at 1 kHz at most)")  # fmt: skip
        if not isinstance(self.window_frames, int) or self.window_frames < 0 or self.window_frames % 4:
            raise bad("window_frames", "must be 0 (the model's streaming window) or a positive multiple of 4")
        rest_hands(self.rest_shape)  # raises naming the shape


    def resolved(self, rate_hz: float, fps: float, *, batches: bool) -> StreamConfig:
        """The config with the automatic values filled in for a tick rate, the model's fps and whether the
        generator runs a batch of windows in one call (``batches``, what speculation needs)."""
        k = self.infer_every_ticks or max(1, int(round(rate_hz / fps)))
        spec = self.speculate
        if spec == "auto":
            spec = batches and one_window_per_model_frame(k, rate_hz, fps)
        b = self.blend_ticks or max(2, k) * (SPECULATIVE_BLEND if spec else 1)
        return dataclasses.replace(self, infer_every_ticks=k, blend_ticks=b, speculate=bool(spec))


def one_window_per_model_frame(infer_every_ticks: int, rate_hz: float, fps: float) -> bool:
    """Whether a window every ``infer_every_ticks`` ticks at ``rate_hz`` is one per model frame (within a quarter
    of a frame): what speculative windows need."""
    return abs(infer_every_ticks / rate_hz - 1.0 / fps) <= 0.25 / fps


def batches_windows(generator: object) -> bool:
    """Whether ``generator`` runs a batch of windows in one call (``predict_windows_quat``)."""
    return callable(getattr(generator, "predict_windows_quat", None))


def rest_hands(shape: str) -> np.ndarray:
    """The rest pose of both hands ``(2, 16, 3)``: a named shape of skeleton.anatomy."""
    try:
        return np.stack([named_shape(shape, 0), named_shape(shape, 1)])
    except ValueError as e:
        raise ValueError(f"stream.rest_shape: {e}") from None


@dataclass(frozen=True)
class StreamOutput:
    t_s: float  # node-clock time of the emitted pose
    arms_aa: np.ndarray  # (6, 3)
    hands_aa: np.ndarray  # (2, 16, 3)
    status: str  # "ok", "warmup", "stalled", "resuming"
    t_in_s: float | None  # arrival time of the newest input frame (None before any)
    unfamiliarity: float = 0.0  # OOD easing weight applied to the live hands (0 = off / familiar, 1 = at rest)


def _smoothstep(x: float) -> float:
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


class ArmHistory:
    """Accepted arm samples (node time, (6, 4) quaternions), bounded, oldest first."""

    def __init__(self, capacity: int, keep_s: float) -> None:
        self.capacity = capacity
        self.keep_s = keep_s
        self._t = np.empty(capacity)
        self._q = np.empty((capacity, N_ARM, 4))
        self.n = 0

    def clear(self) -> None:
        self.n = 0

    @property
    def t_first(self) -> float:
        return float(self._t[0])

    @property
    def t_last(self) -> float:
        return float(self._t[self.n - 1])

    def append(self, t: float, q: np.ndarray) -> None:
        if self.n == self.capacity:
            # drop samples older than keep_s before the newest, and at least half the buffer
            cut = int(np.searchsorted(self._t[: self.n], self._t[self.n - 1] - self.keep_s))
            cut = min(max(cut, self.capacity // 2), self.n - 1)
            keep = self.n - cut
            self._t[:keep] = self._t[cut : self.n]
            self._q[:keep] = self._q[cut : self.n]
            self.n = keep
        self._t[self.n] = t
        self._q[self.n] = q
        self.n += 1

    def resample(self, times: np.ndarray) -> np.ndarray:
        """Quaternions ``(len(times), 6, 4)`` at ``times`` (slerp; held before the first / after the last)."""
        n = self.n
        if n == 0:
            raise RuntimeError("ArmHistory.resample() with no samples")
        t = self._t[:n]
        if n == 1:
            return np.broadcast_to(self._q[0], (len(times), N_ARM, 4)).copy()
        # np.clip as minimum/maximum (bit for bit on these finite values, without its dispatch)
        i1 = np.minimum(np.maximum(np.searchsorted(t, times, side="right"), 1), n - 1)
        i0 = i1 - 1
        dt = t[i1] - t[i0]
        u = np.minimum(np.maximum((times - t[i0]) / np.where(dt > 0, dt, 1.0), 0.0), 1.0)
        return unit_quat_slerp(self._q[i0], self._q[i1], u[:, None, None])

    def at(self, t: float) -> list[tuple[float, float, float, float]]:
        """The six quaternions at one time, as Python floats: ``resample(np.array([t]))[0]`` to float64
        rounding, with scalar arithmetic (the tick's path: ``rotations.unit_quats_slerp_floats``)."""
        n = self.n
        if n == 0:
            raise RuntimeError("ArmHistory.at() with no samples")
        if n == 1:
            return [tuple(q) for q in self._q[0].tolist()]
        i1 = min(max(int(self._t[:n].searchsorted(t, side="right")), 1), n - 1)
        t0, t1 = self._t[i1 - 1 : i1 + 1].tolist()
        dt = t1 - t0
        u = min(max((t - t0) / (dt if dt > 0 else 1.0), 0.0), 1.0)
        q0, q1 = self._q[i1 - 1 : i1 + 1].tolist()
        return unit_quats_slerp_floats(q0, q1, u)


class HandWindow:
    """One inference result: hands at ``window_frames`` times from ``t0`` at ``fps``.

    Only the window's last frames are kept (``hands_q`` holds frames ``first_frame .. window_frames - 1``):
    the stream reads a window at ``t_newest - L / fps`` and the newest time only grows while the window
    is in use, so frames before ``window_frames - 2 - L`` are never read (:attr:`StreamingInference.first_frame`).
    A time before ``first_frame`` reads that frame.
    """

    def __init__(self, t0: float, fps: float, hands_q: np.ndarray, window_frames: int | None = None) -> None:
        self.t0, self.fps, self.q = t0, fps, hands_q  # q: (W - first_frame, 2, 16, 4)
        self.window_frames = hands_q.shape[0] if window_frames is None else int(window_frames)
        self.first_frame = self.window_frames - hands_q.shape[0]

    @property
    def t_end(self) -> float:
        return self.t0 + (self.window_frames - 1) / self.fps

    def at(self, t: float) -> np.ndarray:
        w = self.window_frames
        f = min(max((t - self.t0) * self.fps, 0.0), w - 1.0)
        i0 = min(int(f), w - 2)
        u = f - i0
        if i0 < self.first_frame:  # never in the stream (see the class doc); hold the first kept frame
            i0, u = self.first_frame, 0.0
        i0 -= self.first_frame
        if u <= 1e-9:
            return self.q[i0]
        if u >= 1 - 1e-9:
            return self.q[i0 + 1]
        return unit_quat_slerp(self.q[i0], self.q[i0 + 1], u)


def window_hands(gen: Generator, arms_q: np.ndarray, frames: slice, ood_from, profile: StageProfile | None,
                 thread: str) -> tuple[list[np.ndarray], list[float | None]]:  # fmt: skip
    """Windows through the generator: one window of arms ``(W, 6, 4)`` (unit quaternions, as resampled, and
    ``ood_from`` an int or None), or a :func:`speculative_pair` ``(2, W, 6, 4)`` in one network call (``ood_from``
    a pair or None).  Per window its hands ``(n, 2, 16, 4)`` quaternions and its unfamiliarity (or None); with a
    profile, the CPU time of each part is accounted on ``thread``."""
    account = None if profile is None else (lambda stage, cpu_s: profile.add(thread, stage, cpu_s))
    if arms_q.ndim == 3:
        q, u = gen.predict_window_quat(arms_q, frames, ood_from=ood_from, account=account, quats=True)
        return [q], [u]
    hands, us = gen.predict_windows_quat(arms_q, frames, ood_from=ood_from, account=account)
    return list(hands), (us or [None] * len(hands))


def speculative_pair(arms_q: np.ndarray) -> np.ndarray:
    """Two windows from a window of arms ``(W, 6, 4)`` (``[stream] speculate``), ``(2, W, 6, 4)``: the window, and
    the next one (the same frame times one model frame later), each with its newest frame *extrapolated*: the
    rotation of the two frames before it continued at the same rate (a slerp to twice past the older one).
    The next window's newest frame has not arrived yet; the window's own is extrapolated as well so that the
    two kinds of window are alike and the stream does not alternate between them (docs/node.md, "Speculative
    windows")."""
    pair = np.empty((2,) + arms_q.shape)
    pair[0, :-1] = arms_q[:-1]
    pair[0, -1] = unit_quat_slerp(arms_q[-3], arms_q[-2], 2.0)
    pair[1, :-1] = arms_q[1:]
    pair[1, -1] = unit_quat_slerp(arms_q[-2], arms_q[-1], 2.0)
    return pair


def bad_hands(q: object, frames: tuple[int, ...]) -> str | None:
    """What is wrong with one window's hands from a generator (None: unit quaternions ``(frames, 2, 16, 4)``,
    finite).  :class:`~b2h_robot.model.HandGenerator` checks its output itself; this guards any generator."""
    shape = getattr(q, "shape", None)
    if shape != (*frames, 2, N_HAND, 4):
        return f"the generator gave hands of shape {shape}, expected {(*frames, 2, N_HAND, 4)}"
    if not np.isfinite(q).all():
        return f"the generator gave {int(np.count_nonzero(~np.isfinite(q)))} non-finite hand value(s) (NaN or inf)"
    return None


def error_text(e: BaseException) -> str:
    """A model error for the logs: a ValueError's message (it names the model file and what is wrong), else the
    exception's type too."""
    text = str(e).strip() or type(e).__name__
    return text if type(e) is ValueError else f"{type(e).__name__}: {text}"


class _InferenceWorker:
    """One background thread running the model (onnxruntime releases the GIL while it computes)."""

    def __init__(self, gen: Generator, frames: slice, ood: bool = False, profile: StageProfile | None = None) -> None:
        self.gen = gen
        self.frames = frames
        self._n = (len(range(*frames.indices(int(gen.window_frames)))),)  # the frames of a window's hands
        self.ood = ood
        self.profile = profile
        self._jobs: queue.Queue = queue.Queue(maxsize=1)
        self._done: queue.Queue = queue.Queue()
        self._busy = threading.Event()
        self._thread = threading.Thread(target=self._run, name="b2h-inference", daemon=True)
        self._thread.start()

    @property
    def busy(self) -> bool:
        return self._busy.is_set()

    def submit(self, t0: float, arms_q: np.ndarray, tick: int, ood_from: int = 0,
               spec_t0: float | None = None) -> None:  # fmt: skip
        """One window ``(W, 6, 4)``, or with ``spec_t0`` a :func:`speculative_pair` and ``ood_from`` a pair."""
        self._busy.set()
        self._jobs.put((t0, arms_q, tick, ood_from, spec_t0))

    def results(self) -> list[tuple]:
        out = []
        while True:
            try:
                out.append(self._done.get_nowait())
            except queue.Empty:
                return out

    def _run(self) -> None:
        prof = self.profile
        if prof is not None:
            prof.thread_start(WORKER_THREAD)
        try:
            while True:
                job = self._jobs.get()
                if job is None:
                    return
                t0, arms_q, tick, ood_from, spec_t0 = job
                c0 = time.perf_counter()
                qs: list = [None] if spec_t0 is None else [None, None]
                us: list = [None] * len(qs)
                errs: list = [None] * len(qs)
                try:
                    qs, us = window_hands(self.gen, arms_q, self.frames, ood_from if self.ood else None, prof,
                                          WORKER_THREAD)  # fmt: skip
                    errs = [bad_hands(q, self._n) for q in qs]
                    qs = [None if e else q for q, e in zip(qs, errs, strict=True)]
                except Exception as e:  # noqa: BLE001 - reported as a model error on the loop's thread
                    qs, errs = [None] * len(us), [error_text(e)] * len(us)
                dt = time.perf_counter() - c0
                self._done.put((t0, qs[0], dt, tick, us[0], False, errs[0]))
                if spec_t0 is not None:
                    self._done.put((spec_t0, qs[1], 0.0, tick, us[1], True, errs[1]))
                self._busy.clear()
        finally:
            if prof is not None:
                prof.thread_stop(WORKER_THREAD)

    def stop(self) -> None:
        # the stop sentinel must get into the queue: a job still waiting there (handed over just before the
        # node stopped) is dropped, else the worker would take that job and then wait forever for another
        while True:
            try:
                self._jobs.put_nowait(None)
                break
            except queue.Full:
                try:
                    self._jobs.get_nowait()
                except queue.Empty:
                    pass
        self._thread.join(timeout=2.0)


class StreamingInference:
    """Feed frames with :meth:`push`, get one pose per tick from :meth:`tick` (see the module doc).

    With :meth:`start_worker` (the node does this for live, paced sources) the model runs on a
    background thread: a due window is resampled on the loop's thread and handed over, and the
    finished window joins the blend at the first tick after it is ready, so neither the tick nor the
    next datagram ever waits for the model.  Without it (virtual time, evaluation, tests) inference
    is synchronous and fully deterministic.
    """

    def __init__(
        self,
        generator: Generator,
        config: StreamConfig | None = None,
        *,
        metrics: NodeMetrics | None = None,
        rate_hz: float = 60.0,
        clock=time.perf_counter,
    ) -> None:
        cfg = config or StreamConfig()
        cfg.validate(int(generator.window_frames))
        w = cfg.window_frames or int(getattr(generator, "stream_window_frames", generator.window_frames))
        if w != generator.window_frames:
            try:
                generator = generator.with_window(w)
            except ValueError as e:
                raise ValueError(f"stream.window_frames: {e}") from None
        self.gen = generator
        self.W = int(generator.window_frames)
        self.fps = float(generator.fps)
        cfg.validate(self.W)
        batches = batches_windows(generator)
        self.cfg = cfg.resolved(rate_hz, self.fps, batches=batches)
        if self.cfg.speculate and not batches:
            raise ValueError(f"stream.speculate needs a generator that runs a batch of windows "
                             f"(predict_windows_quat); {type(generator).__name__} has none")  # fmt: skip
        if self.cfg.speculate and not one_window_per_model_frame(self.cfg.infer_every_ticks, rate_hz, self.fps):
            raise ValueError(
                f"stream.speculate needs one window per model frame (infer_every_ticks = 0, auto), got "
                f"infer_every_ticks = {self.cfg.infer_every_ticks} at {rate_hz:g} Hz and a {self.fps:g} fps model"
            )
        self.metrics = metrics if metrics is not None else NodeMetrics()
        self._clock = clock
        keep_s = self.W / self.fps + 1.0
        self.history = ArmHistory(self.cfg.history_samples, keep_s)
        self._rest_q = aa_to_quat(rest_hands(self.cfg.rest_shape))
        self._offset: float | None = None  # node time - sender time
        self._last_sender_t: float | None = None
        self._last_arrival: float | None = None
        self._windows: list[tuple[HandWindow, int]] = []
        self._tick = 0
        self._ticks_since_infer = 10**9
        self._new_since_infer = False
        self._live_w = 0.0  # 0 = rest, 1 = live output
        self._last_live_q = self._rest_q.copy()
        self._last_arms = np.zeros((N_ARM, 3))
        self._last_tick_now: float | None = None
        self._stalled = True
        self._model_failing = False
        # the window's frame times before its end (seconds)
        self._window_offsets_s = (np.arange(self.W, dtype=np.float64) - (self.W - 1)) / self.fps
        # the window frames a tick can read: from one before W - 1 - L (float rounding) to the end
        self.first_frame = max(0, self.W - 2 - self.cfg.lookahead_frames)
        self._frames = slice(self.first_frame, self.W)
        self._worker: _InferenceWorker | None = None
        self._epoch_t0: float | None = None  # windows starting before this belong to a reset history
        # [stream] speculate: the next window, computed ahead (t0, hands, unfamiliarity), until it is due
        self._spec: tuple[float, np.ndarray, float | None] | None = None
        # out-of-distribution prior: per-window target, filtered value applied to the live hands
        self.ood_on = bool(self.cfg.ood_prior) and getattr(generator, "ood", None) is not None
        if self.cfg.ood_prior and not self.ood_on:
            where = str(getattr(generator, "path", type(generator).__name__))
            note_prior_off(where, getattr(generator, "ood_status", "the generator has no b2h.ood statistics"))
        # unsure until a window with half a window of real input has been judged: start at rest
        self._ood_target = self._ood_u = 1.0 if self.ood_on else 0.0
        self._ood_tally = OodTally(EASED_THRESHOLD, self._ood_u)
        #: per-stage CPU accounting (``b2h-robot run --profile``); None = off
        self.profile: StageProfile | None = None
        # windows the model failed (the hands hold the last good window's pose, or rest): logged at the first,
        # then counted at most every MODEL_ERROR_LOG_EVERY_S, and summed up at the end (model_error_summary)
        self.model_name = str(getattr(generator, "path", type(generator).__name__))
        self._first_model_error: str | None = None
        self._last_model_error: str | None = None
        self._model_errors_unlogged = 0
        self._model_error_logged_at = 0.0
        self._log_clock = time.monotonic  # the rate limit is wall time (for people), also in virtual-time runs
        #: node time of the first of the failed windows since the last good one (None: the last window was good);
        #: failing for longer than stall_timeout_s eases the hands to rest as a stalled input does
        self._failing_since: float | None = None

    # -- background inference ---------------------------------------------------------------------

    def start_worker(self) -> None:
        if self._worker is None:
            self._worker = _InferenceWorker(self.gen, self._frames, self.ood_on, self.profile)

    def stop_worker(self) -> None:
        if self._worker is not None:
            self._worker.stop()
            self._worker = None

    def _collect(self) -> None:
        if self._worker is None:
            return
        for t0, q, dt, _tick, u, speculative, err in self._worker.results():
            if q is None:
                self._model_failed(err or "the window failed")
                continue
            if self._epoch_t0 is not None and t0 < self._epoch_t0:
                continue  # computed on a history that has been reset since
            if speculative:
                self._spec = (t0, q, u)
                continue
            self._add_window(t0, q, u)
            self.metrics.observe("infer", dt)

    # -- input ------------------------------------------------------------------------------------

    def _reject(self, reason: str) -> bool:
        self.metrics.inc(f"rejected.{reason}")
        return False

    def push(self, frame: ArmFrame) -> bool:
        """Admit one frame; returns False (and counts why) when it is rejected."""
        arms = np.asarray(frame.arms_aa, dtype=np.float64)
        if arms.shape != (N_ARM, 3):
            return self._reject("bad_shape")
        rows = arms.tolist()  # six rotations: Python floats cost less than numpy calls here
        if not (all(map(_isfinite, rows[0] + rows[1] + rows[2] + rows[3] + rows[4] + rows[5]))
                and _isfinite(frame.t_s) and _isfinite(frame.t_arrival_s)):  # fmt: skip
            return self._reject("non_finite")
        est = frame.t_arrival_s - frame.t_s
        if self._offset is None:
            self._offset = est
        else:
            lag = est - self._offset
            if lag > self.cfg.clock_resync_s or (
                self._last_sender_t is not None and frame.t_s < self._last_sender_t - self.cfg.clock_resync_s
            ):
                self._offset = est
                self._last_sender_t = None
                self.metrics.inc("clock_resets")
            elif lag < 0:
                self._offset = est
            else:
                self._offset += 1e-3 * lag
        if self._last_sender_t is not None and frame.t_s <= self._last_sender_t:
            return self._reject("duplicate" if frame.t_s == self._last_sender_t else "out_of_order")
        t_node = frame.t_s + self._offset
        h = self.history
        if h.n:
            if t_node <= h.t_last:  # after a clock reset, never go back in node time
                t_node = h.t_last + 1e-6
            gap = t_node - h.t_last
            if gap > self.cfg.max_gap_s:
                h.clear()
                self._windows.clear()
                self._spec = None
                self._epoch_t0 = t_node - (self.W - 1) / self.fps
                self.metrics.inc("gaps_reset")
            elif gap > self.cfg.gap_s:
                self.metrics.inc("gaps_bridged")
        h.append(t_node, finite_aa_to_quats_floats(rows))
        self._last_sender_t = frame.t_s
        self._last_arrival = frame.t_arrival_s
        self._new_since_infer = True
        self.metrics.inc("frames_in")
        return True

    # -- output -----------------------------------------------------------------------------------

    @property
    def last_arrival_s(self) -> float | None:
        """Arrival time of the newest accepted frame (None before any)."""
        return self._last_arrival

    @property
    def last_sender_t(self) -> float | None:
        """Sender timestamp of the newest accepted frame in the current clock epoch."""
        return self._last_sender_t

    @property
    def warming_up(self) -> bool:
        h = self.history
        return h.n == 0 or (h.t_last - h.t_first) < (self.W - 1) / self.fps - 1e-9

    def _infer(self) -> bool:
        h = self.history
        prof = self.profile
        c0 = prof.clock() if prof is not None else 0.0
        t0 = self._clock()
        times = h.t_last + self._window_offsets_s
        arms_q = h.resample(times)  # unit quaternions: the generator takes them without an axis-angle step
        t1 = self._clock()
        # frames before the first sample repeat it (warm-up): the OOD prior judges the real ones
        ood_from = int(np.searchsorted(times, h.t_first - 1e-9)) if self.ood_on else 0
        win_t0 = float(times[0])
        spec_t0 = None
        if self.cfg.speculate:  # the window and the next one, computed ahead, in one call
            arms_q, ood_from = speculative_pair(arms_q), (ood_from, max(0, ood_from - 1))
            spec_t0 = win_t0 + 1.0 / self.fps
        if self._worker is not None:
            self._worker.submit(win_t0, arms_q, self._tick, ood_from, spec_t0)
            self.metrics.observe("resample", t1 - t0)
            if prof is not None:
                prof.add(LOOP_THREAD, "window resample and hand-off", prof.clock() - c0)
            return True
        if prof is not None:
            prof.add(LOOP_THREAD, "window resample", prof.clock() - c0)
        try:
            qs, us = window_hands(self.gen, arms_q, self._frames, ood_from if self.ood_on else None, prof, LOOP_THREAD)
        except ValueError as e:
            for _ in range(2 if spec_t0 is not None else 1):
                self._model_failed(error_text(e))
            return False
        t2 = self._clock()
        errs = [bad_hands(q, (self.W - self.first_frame,)) for q in qs]
        for e in errs:  # each window on its own, as on the worker
            if e is not None:
                self._model_failed(e)
        if spec_t0 is not None and errs[1] is None:
            self._spec = (spec_t0, qs[1], us[1])
        if errs[0] is not None:
            return False
        self._add_window(win_t0, qs[0], us[0])
        self.metrics.observe("resample", t1 - t0)
        self.metrics.observe("infer", t2 - t1)
        return True

    def _model_failed(self, error: str) -> None:
        """A window the model failed (``error`` says why): counted, and the user told (rate-limited)."""
        self.metrics.inc("model_errors")
        if self._failing_since is None and self._last_tick_now is not None:
            self._failing_since = self._last_tick_now
        self._last_model_error = error
        now = self._log_clock()
        if self._first_model_error is None:
            self._first_model_error = error
            self._model_error_logged_at = now
            log_event("model_error", logging.WARNING, model=self.model_name, error=error,
                      effect="the window is dropped; the hands keep the last good window's pose, and ease to rest "
                             "if the model keeps failing",
                      note=f"further failures are counted every {MODEL_ERROR_LOG_EVERY_S:g} s")  # fmt: skip
            return
        self._model_errors_unlogged += 1
        if now - self._model_error_logged_at >= MODEL_ERROR_LOG_EVERY_S:
            log_event("model_errors", logging.WARNING, model=self.model_name,
                      failed_windows=self._model_errors_unlogged, failed_windows_total=self._failed_windows,
                      windows_ok=int(self.metrics.counters["inferences"]), error=error)  # fmt: skip
            self._model_errors_unlogged = 0
            self._model_error_logged_at = now

    @property
    def _failed_windows(self) -> int:
        return int(self.metrics.counters["model_errors"])

    def model_error_summary(self) -> dict | None:
        """The windows the model failed so far (None: none): the model, how many failed and how many joined the
        output (``windows_ok``), the first and the last error."""
        if not self._failed_windows:
            return None
        return {
            "model": self.model_name,
            "failed_windows": self._failed_windows,
            "windows_ok": int(self.metrics.counters["inferences"]),
            "first_error": self._first_model_error,
            "last_error": self._last_model_error,
        }

    def _add_window(self, t0: float, q: np.ndarray, u: float | None) -> None:
        """A finished window joins the blend (and its unfamiliarity becomes the prior's target)."""
        if u is not None:
            self._ood_target = u
        self._windows.append((HandWindow(t0, self.fps, q, self.W), self._tick))
        self.metrics.inc("inferences")
        self._failing_since = None

    def _take_speculative(self) -> bool:
        """Use the window computed ahead if it ends at the newest arm sample (within half a model frame); either
        way it is spent."""
        spec, self._spec = self._spec, None
        if spec is None:
            return False
        t0, q, u = spec
        h = self.history
        if abs(t0 + (self.W - 1) / self.fps - h.t_last) > 0.5 / self.fps:
            self.metrics.inc("speculative_missed")
            return False
        self._add_window(t0, q, u)
        self.metrics.inc("speculative_windows")
        return True

    def _blended(self, t: float) -> np.ndarray:
        # the newest window that has faded in fully replaces all before it: start from it (the older
        # windows are dropped unread), then slerp each newer one in by its weight
        wins = self._windows
        tick, b = self._tick, self.cfg.blend_ticks
        first = 0
        for i in range(len(wins) - 1, 0, -1):
            if (tick - wins[i][1] + 1) / b >= 1.0:
                first = i
                break
        del wins[:first]
        out = wins[0][0].at(t)
        for win, start in wins[1:]:
            out = unit_quat_slerp(out, win.at(t), (tick - start + 1) / b)
        return out

    def tick(self, now: float) -> StreamOutput:
        """One output pose for node time ``now`` (monotonic seconds, or virtual time in batch runs)."""
        self._collect()
        dt = 0.0 if self._last_tick_now is None else max(0.0, now - self._last_tick_now)
        self._last_tick_now = now
        h = self.history
        stalled = self._last_arrival is None or now - self._last_arrival > self.cfg.stall_timeout_s or h.n == 0
        if stalled and not self._stalled:
            self.metrics.inc("stalls")
        self._stalled = stalled
        # the model has failed every window for a while: the hands ease to rest as on a stall (the input is still
        # live, so inference goes on trying and the hands come back with the next good window)
        model_failing = self._failing_since is not None and now - self._failing_since > self.cfg.stall_timeout_s
        if model_failing and not self._model_failing:
            self.metrics.inc("model_stalls")
        self._model_failing = model_failing
        resting = stalled or model_failing
        self._ticks_since_infer += 1
        t_emit = (h.t_last if h.n else now) - self.cfg.lookahead_frames / self.fps
        t0 = self._clock()
        arms_q = h.at(t_emit) if h.n else None
        if not resting and self._windows:
            live = self._blended(t_emit)
            self._last_live_q = self._ood_ease(live, dt) if self.ood_on else live
        rate = dt / self.cfg.ease_s
        self._live_w = max(0.0, self._live_w - rate) if resting or not self._windows else min(1.0, self._live_w + rate)
        w = _smoothstep(self._live_w)
        if w >= 1.0:
            hands_q = self._last_live_q
        elif w <= 0.0:
            hands_q = self._rest_q
        else:
            hands_q = unit_quat_slerp(self._rest_q, self._last_live_q, w)
        hands = unit_quat_to_aa(hands_q)
        if arms_q is not None:  # six rotations in Python floats (ArmHistory.at)
            self._last_arms = np.array(unit_quats_to_aa_floats(arms_q))
        self.metrics.observe("blend", self._clock() - t0)
        if resting:
            status = "stalled"
        elif self.warming_up:
            status = "warmup"
        elif w < 1.0:
            status = "resuming"
        else:
            status = "ok"
        self._tick += 1
        return StreamOutput(
            t_s=float(t_emit),
            arms_aa=self._last_arms.copy(),
            hands_aa=hands,
            status=status,
            t_in_s=self._last_arrival,
            unfamiliarity=self._ood_u,
        )

    def _ood_ease(self, live_q: np.ndarray, dt: float) -> np.ndarray:
        """Follow the newest window's unfamiliarity (first-order filter) and ease ``live_q`` toward rest by it."""
        u = self._ood_u + (self._ood_target - self._ood_u) * (1.0 - math.exp(-dt / self.cfg.ood_smooth_s))
        self._ood_u = u
        self._ood_tally.observe(u)
        if u >= 1.0 - 1e-6:
            return self._rest_q
        return unit_quat_slerp(live_q, self._rest_q, u) if u > 1e-6 else live_q

    def ood_summary(self) -> dict:
        """The out-of-distribution prior so far: on/off and why, the current value, easing, mean, max, ticks."""
        out = self._ood_tally.summary(self.ood_on, ood_prior_status(self.gen, self.cfg.ood_prior))
        out["window_unfamiliarity"] = round(self._ood_target, 4)
        return out

    def infer_if_due(self) -> bool:
        """Compute a new window if one is due (new input, ``infer_every_ticks`` ticks since the last).

        The node calls this *after* the tick's frame has gone to the sinks, so inference never sits
        between a datagram and its command; the window serves from the next tick on.
        """
        if self._stalled or not self._new_since_infer or self._ticks_since_infer < self.cfg.infer_every_ticks:
            return False
        if self._spec is not None and self.history.n and self._take_speculative():
            self._ticks_since_infer = 0
            self._new_since_infer = False
            return True
        if self._worker is not None and self._worker.busy:
            self.metrics.inc("infer_deferred_busy")
            return False
        if self.history.n == 0:
            return False
        ok = self._infer()
        # a window that failed is spent too: the next try is the next one due (as on the worker), not every tick
        self._ticks_since_infer = 0
        self._new_since_infer = False
        return ok

    def step(self, now: float) -> StreamOutput:
        """One tick exactly as the node runs it: emit the pose, then infer if due (offline use, tests)."""
        out = self.tick(now)
        self.infer_if_due()
        return out
