"""The accuracy cost of lookahead: stream a clip exactly as the node does, for several L.

:class:`StreamingPredictor` turns an arm clip ``(T, 6, 3)`` at the model's fps into hands
``(T, 2, 16, 3)`` by running :class:`~b2h_robot.node.stream.StreamingInference` on virtual time with
the node's own tick sequence (``tick`` then ``infer_if_due``) at the node's tick rate: frame i is
pushed when it "arrives" at t = i / fps, and the hand pose for frame i is the one the node emits on
the first tick whose pose time reaches t_i, i.e. once frame i + L has arrived.  After the clip ends
the last arm frame is held for L more frames (a live sender that stops moving), so every frame gets
a pose.  The warm-up (padding by the first frame) and the ease-in from rest at start are part of
the node's behaviour and are included; ``skip_frames`` in :func:`lookahead_curve` reports the
steady state without them.

``b2h-robot eval --lookahead 0,2,4,8,16,32`` scores one predictor per L (``stream_L<L>``, see
:func:`streaming_predictors`) next to the full-context model (``model`` = ``predict_long``, the planned
mode) and the baselines; with a model that carries ``b2h.ood`` each L also gets ``stream_L<L>_raw``,
the same stream with the out-of-distribution prior off.  :attr:`StreamingPredictor.last_unfamiliarity`
holds the easing weight of each frame's pose.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from b2h_robot.node.stream import StreamConfig, StreamingInference, batches_windows
from b2h_robot.sources.base import ArmFrame

__all__ = ["StreamingPredictor", "check_lookahead", "check_window", "lookahead_problem", "parse_lookaheads",
           "streaming_predictors", "streaming_window", "DEFAULT_LOOKAHEADS"]

DEFAULT_LOOKAHEADS = (0, 2, 4, 8, 16, 32)


def streaming_window(generator, window_frames: int = 0) -> int:
    """The window (frames) the node streams ``generator`` at: ``[stream] window_frames`` when set (non-zero), else
    the model's streaming window (``b2h.stream_window_frames``, else its trained window)."""
    return int(window_frames or getattr(generator, "stream_window_frames", generator.window_frames))


def lookahead_problem(value: object, window: int) -> str | None:
    """What is wrong with ``value`` as a lookahead for a streaming window of ``window`` frames (the bound that
    applies: below the window), to follow the option's name; None for a good one."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < window:
        return (f"must be an integer in [0, {window - 1}] frames (below the model's streaming window, {window} "
                f"frames), got {value!r}")  # fmt: skip
    return None


def check_window(window_frames: int, generator, option: str) -> None:
    """A ValueError naming ``option`` (``stream.window_frames``, with the config file's path) unless ``generator`` can
    run windows of ``window_frames`` frames (0 = its streaming window): a positive multiple of 4 up to its trained
    window, on a graph with a dynamic time axis unless it is the model's own window."""
    frames = streaming_window(generator, window_frames)
    if frames == generator.window_frames:
        return
    trained_frames = int(getattr(generator, "trained_window_frames", generator.window_frames))
    if frames <= 0 or frames % 4 or frames > trained_frames:
        own_frames = streaming_window(generator)
        raise ValueError(f"{option}: must be 0 (the model's streaming window, {own_frames} frames) or a positive "
                         f"multiple of 4 up to the model's trained window of {trained_frames} frames, got "
                         f"{window_frames!r}")  # fmt: skip
    try:
        generator.with_window(frames)
    except ValueError as e:  # a graph whose time axis is fixed (the message names the model and what to do)
        raise ValueError(f"{option} = {window_frames!r}: {e}") from None


def check_lookahead(value: object, generator, option: str, window_frames: int = 0) -> None:
    """A ValueError naming ``option`` (``--lookahead``, ``stream.lookahead_frames``) unless ``value`` is below the
    window the node streams ``generator`` at (:func:`streaming_window`)."""
    problem = lookahead_problem(value, streaming_window(generator, window_frames))
    if problem is not None:
        raise ValueError(f"{option}: {problem}")


def parse_lookaheads(text: str, window: int | None = None) -> list[int]:
    """``--lookahead``'s comma-separated frame counts; each checked against the streaming window ``window`` when
    given (:func:`streaming_predictors` checks them against the model's)."""
    try:
        vals = [int(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"--lookahead: expected comma-separated frame counts like 0,2,4,8, got {text!r}") from None
    if not vals:
        raise ValueError(f"--lookahead: expected comma-separated frame counts like 0,2,4,8, got {text!r}")
    for v in vals:
        if v < 0:
            raise ValueError(f"--lookahead: each value must be a number of frames >= 0 (below the model's streaming "
                             f"window), got {v} in {text!r}")  # fmt: skip
        problem = None if window is None else lookahead_problem(v, window)
        if problem is not None:
            raise ValueError(f"--lookahead: each value {problem} in {text!r}")
    return vals


class StreamingPredictor:
    """``predictor(arms (T, 6, 3)) -> hands (T, 2, 16, 3)`` through the node's streaming inference."""

    def __init__(
        self,
        generator,
        lookahead_frames: int,
        *,
        config: StreamConfig | None = None,
        rate_hz: float = 60.0,
        ood_prior: bool | None = None,
    ):
        base = config or StreamConfig()
        self.cfg = dataclasses.replace(base, lookahead_frames=int(lookahead_frames))
        if ood_prior is not None:
            self.cfg = dataclasses.replace(self.cfg, ood_prior=bool(ood_prior))
        self.last_unfamiliarity: np.ndarray | None = None
        self.cfg.validate(int(generator.window_frames))
        self.gen = generator
        self.rate_hz = float(rate_hz)
        self.cfg = self.cfg.resolved(self.rate_hz, float(generator.fps), batches=batches_windows(generator))

    def __call__(self, arms_aa: np.ndarray) -> np.ndarray:
        arms = np.asarray(arms_aa, dtype=np.float64)
        fps = float(self.gen.fps)
        L = self.cfg.lookahead_frames
        T = arms.shape[0]
        stream = StreamingInference(self.gen, self.cfg, rate_hz=self.rate_hz)
        feed = np.concatenate([arms, np.repeat(arms[-1:], L, axis=0)]) if L else arms
        out = np.empty((T, 2, 16, 3))
        unf = np.zeros(T)
        filled = np.zeros(T, dtype=bool)
        period = 1.0 / self.rate_hz
        n_ticks = int(np.ceil((len(feed) - 1) / fps / period)) + 2
        j = 0
        for k in range(n_ticks):
            now = k * period
            while j < len(feed) and j / fps <= now + 1e-9:
                stream.push(ArmFrame(t_s=j / fps, arms_aa=feed[j], t_arrival_s=j / fps))
                j += 1
            o = stream.tick(now)
            stream.infer_if_due()
            i = int(np.floor(o.t_s * fps + 1e-6))  # the newest frame whose time the pose has reached
            if 0 <= i < T and not filled[i]:
                out[i] = o.hands_aa
                unf[i] = o.unfamiliarity
                filled[i] = True
        # a tick rate below the input rate skips frames: those take the next pose emitted after them
        have = np.flatnonzero(filled)
        for i in np.flatnonzero(~filled):
            nxt = np.searchsorted(have, i)
            out[i] = out[have[min(nxt, len(have) - 1)]]
            unf[i] = unf[have[min(nxt, len(have) - 1)]]
        self.last_unfamiliarity = unf if stream.ood_on else None
        return out


def streaming_predictors(generator, lookaheads: list[int], option: str = "--lookahead",
                         ) -> dict[str, StreamingPredictor]:  # fmt: skip
    """One :class:`StreamingPredictor` per lookahead, named ``stream_L<L>`` (the predictors of ``eval --lookahead``).

    With a model that carries ``b2h.ood`` each L also gets ``stream_L<L>_raw``: the prior off.  A lookahead not
    below the model's streaming window is refused naming ``option`` and the window.
    """
    for L in lookaheads:
        check_lookahead(L, generator, option)
    out: dict[str, StreamingPredictor] = {}
    for L in lookaheads:
        out[f"stream_L{L}"] = StreamingPredictor(generator, L)
        if getattr(generator, "ood", None) is not None:
            out[f"stream_L{L}_raw"] = StreamingPredictor(generator, L, ood_prior=False)
    return out
