"""The node loop: a fixed-rate scheduler that turns a driver's poses into sink frames.

A *driver* produces one pose per tick: :class:`StreamDriver` (a live or replayed source through
:class:`~b2h_robot.node.stream.StreamingInference`) or :class:`PlannedDriver` (a known trajectory
with full-context hands).  For each distinct ``sink.hand`` the node builds one
``b2h_robot.retarget.HandPipeline`` and puts its :class:`RobotCommand` into ``NodeFrame.robot``,
then hands the frame to every sink through the one :class:`Sink` interface.

Scheduling (``sync``):

- ``"input"`` (default): ticks at ``rate_hz`` on average, phase-locked to the input.  A tick fires
  as soon as new input has arrived and at least 0.75 of a period has passed since the last tick; if
  no input comes, a watchdog tick fires after 1.25 periods while input is live (1 period once it has
  stalled).  An input stream at the tick rate is therefore processed the moment it arrives
  (latency = processing time, not up to a period of waiting); the tick rate stays within
  [0.8, 1.33] x ``rate_hz``.
- ``"clock"``: strict ticks every ``1 / rate_hz`` seconds regardless of input.

A source that is not paced (``replay:...?speed=0``) runs on *virtual time*: ticks every
``1 / rate_hz`` of source time, as fast as the CPU allows, with the same stream logic.

Shutdown (:meth:`Node.stop`, SIGINT/SIGTERM in ``b2h-robot run``): every sink is told to go to rest,
then closed (even if another one fails), then the source is closed.
"""

from __future__ import annotations

import collections
import logging
import math
import os
import resource
import select
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from b2h_robot.model.ood import EASED_THRESHOLD
from b2h_robot.node.driver import Driver
from b2h_robot.node.log import log_event
from b2h_robot.node.metrics import NodeMetrics, OodTally
from b2h_robot.node.planned import PlannedMotion
from b2h_robot.node.profile import LOOP_THREAD, StageProfile
from b2h_robot.node.stream import StreamingInference, StreamOutput
from b2h_robot.retarget.command import RobotCommand
from b2h_robot.retarget.pipeline import HandPipeline
from b2h_robot.sinks.base import NodeFrame, Sink
from b2h_robot.sources.base import ArmFrame, Source

__all__ = ["LoopConfig", "Node", "StreamDriver", "PlannedDriver", "SYNC_MODES", "RATE_RANGE_HZ"]

SYNC_MODES = ("input", "clock")
STAGE_POLL = "drain, decode and admit input"
STAGE_POSE = "tick pose (windows, blend, ease)"
GIL_SWITCH_INTERVAL_S = 0.0005
RATE_RANGE_HZ = (30.0, 120.0)


@dataclass
class LoopConfig:
    rate_hz: float = 60.0
    sync: str = "input"
    duration_s: float | None = None  # stop after this many (node or virtual) seconds
    status_every_s: float = 5.0  # a "status" log line this often (0 = never)

    def validate(self) -> None:
        lo, hi = RATE_RANGE_HZ
        if not isinstance(self.rate_hz, (int, float)) or not lo <= self.rate_hz <= hi:
            raise ValueError(f"node.rate_hz must be in [{lo:g}, {hi:g}] Hz, got {self.rate_hz!r}")
        if self.sync not in SYNC_MODES:
            raise ValueError(f"node.sync must be one of {SYNC_MODES}, got {self.sync!r}")
        if self.duration_s is not None and not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"node.duration_s must be a positive number of seconds, got {self.duration_s!r}")
        if not (math.isfinite(self.status_every_s) and self.status_every_s >= 0):
            raise ValueError(f"node.status_every_s must be >= 0, got {self.status_every_s!r}")


# -- drivers -------------------------------------------------------------------------------------


class StreamDriver:
    """A source through streaming inference (a :class:`~b2h_robot.node.driver.Driver`)."""

    kind = "stream"

    def __init__(self, source: Source, stream: StreamingInference) -> None:
        self.source = source
        self.stream = stream
        self.paced = bool(source.paced)
        self._pending: collections.deque[ArmFrame] = collections.deque()
        self._switch_interval: float | None = None

    @property
    def name(self) -> str | None:
        """The source's name as it is now: a UDP source bound to port 0 names the port it got once open."""
        return self.source.name

    def file_paths(self) -> tuple[list[tuple[str, Path]], list[tuple[str, Path]]]:
        return self.source.input_paths(), self.source.output_paths()

    def open(self) -> None:
        self.source.open()
        if self.paced:  # live input: the model runs beside the loop, never in front of a datagram
            self.stream.start_worker()
            # The worker's numpy pre/post-processing holds the GIL; with CPython's default 5 ms switch
            # interval the loop could wait that long for it.  0.5 ms bounds the wait (measured: p99
            # datagram -> command 6.5 ms -> 3-4 ms, docs/performance.md).  Process-wide; restored on close.
            self._switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(min(self._switch_interval, GIL_SWITCH_INTERVAL_S))

    def close(self) -> None:
        self.stream.stop_worker()
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None
        self.source.close()

    def fileno(self) -> int | None:
        return self.source.fileno()

    def poll(self) -> int:
        """Paced: drain the source into the stream; returns how many frames were accepted."""
        n = 0
        for f in self.source.poll():
            n += self.stream.push(f)
        return n

    # virtual time (unpaced sources)
    def first_time(self) -> float | None:
        while not self._pending and not self.source.finished:
            self._pending.extend(self.source.poll())
        return self._pending[0].t_arrival_s if self._pending else None

    def advance_to(self, t: float) -> int:
        n = 0
        while True:
            while self._pending and self._pending[0].t_arrival_s <= t + 1e-6:
                n += self.stream.push(self._pending.popleft())
            if self._pending or self.source.finished:
                return n
            self._pending.extend(self.source.poll())

    @property
    def exhausted(self) -> bool:
        return self.source.finished and not self._pending

    @property
    def metrics(self) -> NodeMetrics:
        return self.stream.metrics

    @property
    def last_arrival_s(self) -> float | None:
        return self.stream.last_arrival_s

    @property
    def last_input_s(self) -> float | None:
        h = self.stream.history
        return None if h.n == 0 else h.t_last

    def ood_summary(self) -> dict[str, Any]:
        return self.stream.ood_summary()

    def model_error_summary(self) -> dict[str, Any] | None:
        """The windows the model failed (None: none; :meth:`StreamingInference.model_error_summary`)."""
        return self.stream.model_error_summary()

    def tick(self, now: float) -> StreamOutput:
        return self.stream.tick(now)

    def after_tick(self) -> None:
        self.stream.infer_if_due()

    def request_calibration(self) -> bool:
        return self.source.request_calibration()

    def counters(self) -> dict[str, Any]:
        return self.source.counters.as_dict()


class PlannedDriver:
    """A known trajectory with full-context hands, played from the node's start (or virtual t = 0)
    (a :class:`~b2h_robot.node.driver.Driver`)."""

    kind = "planned"
    metrics = None  # the node keeps its own
    last_arrival_s = None  # no input stream
    last_input_s = None

    def __init__(
        self,
        motion: PlannedMotion,
        *,
        speed: float = 1.0,
        loop: bool = False,
        paced: bool = True,
        input_paths: list[tuple[str, Path]] | None = None,
    ) -> None:
        """``input_paths``: the files the motion was read from (its source's :meth:`Source.input_paths`)."""
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"planned speed must be > 0, got {speed}")
        self.motion, self.speed, self.loop, self.paced = motion, float(speed), bool(loop), bool(paced)
        self._input_paths = list(input_paths or [])
        self.name = f"planned ({motion.n_frames} frames at {motion.fps:g} fps)"
        self._t0: float | None = None
        self._done = False
        self._ood = OodTally(EASED_THRESHOLD)

    def file_paths(self) -> tuple[list[tuple[str, Path]], list[tuple[str, Path]]]:
        return list(self._input_paths), []

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def fileno(self) -> int | None:
        return None

    def poll(self) -> int:
        return 0

    def first_time(self) -> float | None:
        return 0.0

    def advance_to(self, t: float) -> int:
        return 0

    @property
    def exhausted(self) -> bool:
        return self._done

    def tick(self, now: float) -> StreamOutput:
        if self._t0 is None:
            self._t0 = now
        t = (now - self._t0) * self.speed
        dur = self.motion.duration_s
        if self.loop and dur > 0:
            t = t % (dur + 1.0 / self.motion.fps)
        elif t >= dur:
            self._done = True
        arms, hands = self.motion.sample(t)
        u = self.motion.unfamiliarity_at(t)
        self._ood.observe(u)
        return StreamOutput(t_s=now, arms_aa=arms, hands_aa=hands, status="ok", t_in_s=None, unfamiliarity=u)

    def after_tick(self) -> None:
        pass

    def request_calibration(self) -> bool:
        return False

    def ood_summary(self) -> dict[str, Any]:
        """The full-context prior's easing of the frames played so far (``predict_long``, no time filter)."""
        return self._ood.summary(self.motion.unfamiliarity is not None, self.motion.ood_status)

    def counters(self) -> dict[str, Any]:
        return {"received": 0, "accepted": 0, "rejected": {}}


# -- the node ------------------------------------------------------------------------------------


class Node:
    def __init__(
        self,
        driver: Driver,
        sinks: list[Sink],
        config: LoopConfig | None = None,
        *,
        metrics: NodeMetrics | None = None,
        sink_labels: list[str] | None = None,
    ) -> None:
        """``sink_labels``: how errors name each sink (the URIs the user gave; default: each sink's name)."""
        from b2h_robot.retarget.pipeline import check_one_profile_per_name

        self.driver = driver
        self.sinks = list(sinks)
        labels = [s.name for s in self.sinks] if sink_labels is None else list(sink_labels)
        if len(labels) != len(self.sinks):
            raise ValueError(f"sink_labels: {len(labels)} labels for {len(self.sinks)} sinks")
        # the profile each sink loaded (a file given by path included), not one reloaded by name from hw/; two
        # different files under one hand name would meet in one pipeline: refused now, before any sink opens
        self._hand_profiles = [(label, h, prof) for label, s in zip(labels, self.sinks, strict=True)
                               for h, prof in sink_hand_profiles(s)]  # fmt: skip
        self._profile_by_name = check_one_profile_per_name([(who, prof) for who, _, prof in self._hand_profiles])
        self.cfg = config or LoopConfig()
        self.cfg.validate()
        if metrics is None:
            metrics = driver.metrics if driver.metrics is not None else NodeMetrics()
        self.metrics = metrics
        self.pipelines: dict[str, HandPipeline] = {}
        self._stop = threading.Event()
        self._calib = threading.Event()
        self.seq = 0
        self.t_origin = 0.0
        self.failed: str | None = None
        self._opened: list[Sink] = []
        self._wall = (0.0, 0.0)
        self._cpu = (0.0, 0.0)
        self.profile: StageProfile | None = None

    def enable_profile(self) -> StageProfile:
        """Account CPU time per stage on the loop and the inference worker (before :meth:`run`)."""
        if self.profile is None:
            self.profile = StageProfile()
            if isinstance(self.driver, StreamDriver):
                self.driver.stream.profile = self.profile
        return self.profile

    def file_paths(self) -> tuple[list[tuple[str, Path]], list[tuple[str, Path]]]:
        """The files the run reads and writes, ``(what, path)`` pairs: its source's (a replayed clip, an arm
        profile; a VMC calibration to write) and each sink's outputs (a recording, a video, a frames folder)."""
        inputs, outputs = self.driver.file_paths()
        return inputs, outputs + [p for s in self.sinks for p in s.output_paths()]

    # -- control (thread- and signal-safe) ---------------------------------------------------------

    def stop(self) -> None:
        self._stop.set()

    def request_calibration(self) -> None:
        self._calib.set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    # -- lifecycle ---------------------------------------------------------------------------------

    def open(self) -> None:
        used = self._hand_profiles
        hands = list(dict.fromkeys(h for _, h, _ in used))
        first = {h: prof for _, h, prof in reversed(used)}  # the first sink's profile of each hand
        for h in hands:
            self.pipelines[h] = HandPipeline(self._profile_by_name[first[h].name])
        for s in self.sinks:
            bind = getattr(s, "bind_node_metrics", None)  # sinks that record the node's metrics (MCAP)
            if callable(bind):
                bind(self.metrics_dict)
            bind_stop = getattr(s, "bind_stop_event", None)  # sinks whose open can take long (servos eased in)
            if callable(bind_stop):
                bind_stop(self._stop)
            s.open()
            self._opened.append(s)
        self.driver.open()
        log_event(
            "node_open",
            driver=self.driver.kind,
            source=self.driver.name,
            sinks=[s.name for s in self.sinks],
            robot_hands=hands,
            rate_hz=self.cfg.rate_hz,
            sync=self.cfg.sync,
            paced=self.driver.paced,
            ood_prior=self._ood().get("status"),
        )

    def shutdown(self) -> None:
        """Every opened sink to rest, then closed; then the source. Errors are logged, never raised."""
        for s in self._opened:
            try:
                s.go_rest()
            except Exception as e:  # noqa: BLE001 - shutdown must reach every sink
                log_event("sink_rest_failed", logging.ERROR, sink=s.name, error=repr(e))
        for s in self._opened:
            try:
                s.close()
            except Exception as e:  # noqa: BLE001
                log_event("sink_close_failed", logging.ERROR, sink=s.name, error=repr(e))
                if self.failed is None:  # a recording that could not be saved is a failed run (exit 1)
                    self.failed = f"sink {s.name} close: {e!r}"
        self._opened = []
        try:
            self.driver.close()
        except Exception as e:  # noqa: BLE001
            log_event("source_close_failed", logging.ERROR, error=repr(e))

    def run(self) -> dict[str, Any]:
        """Open, loop until stopped / duration / end of a finite source, shut down; returns metrics."""
        self._wall = (time.monotonic(), 0.0)
        self._cpu = (time.process_time(), 0.0)
        prof = self.profile
        try:
            self.open()
            if prof is not None:  # the ticks only: opening and shutting down are not per-tick costs
                prof.start()
                prof.thread_start(LOOP_THREAD)
            if self.driver.paced:
                self._run_paced()
            else:
                self._run_virtual()
        except Exception as e:  # opening or running failed: the log line and the metrics say so (then re-raised)
            if self.failed is None:
                self.failed = str(e).strip() or type(e).__name__
            raise
        finally:
            if prof is not None:
                prof.thread_stop(LOOP_THREAD)
                prof.stop(self.seq)
            self.shutdown()
            self._report_model_errors()
            self._wall = (self._wall[0], time.monotonic())
            self._cpu = (self._cpu[0], time.process_time())
            log_event("node_stopped", frames_out=self.seq, failed=self.failed)
        return self.metrics_dict()

    def _report_model_errors(self) -> None:
        """A summary warning if the model failed windows; a run in which every window failed (the hands never left
        rest) is a failed run (exit 1), as one whose sink failed."""
        summary = getattr(self.driver, "model_error_summary", lambda: None)()
        if not summary:
            return
        every = summary["windows_ok"] == 0
        log_event("model_error_summary", logging.ERROR if every else logging.WARNING, **summary)
        if every and self.failed is None:
            self.failed = (f"model {summary['model']}: every window failed ({summary['failed_windows']}), the hands "
                           f"stayed at rest: {summary['first_error']}")  # fmt: skip

    # -- loops -------------------------------------------------------------------------------------

    def _check_calibration(self) -> None:
        if self._calib.is_set():
            self._calib.clear()
            ok = self.driver.request_calibration()
            log_event("calibration_requested", accepted=ok)

    def _run_paced(self) -> None:
        clock = time.monotonic
        period = 1.0 / self.cfg.rate_hz
        input_sync = self.cfg.sync == "input" and self.driver.fileno() is not None
        start = clock()
        self.t_origin = start
        last_tick = start - period
        next_deadline = start
        last_status = start
        fresh = False
        fd = self.driver.fileno()
        prof = self.profile
        pclock = prof.clock if prof is not None else None
        while not self._stop.is_set():
            now = clock()
            if input_sync:
                live = self._input_live(now, period)
                target = last_tick + (0.75 if fresh else (1.25 if live else 1.0)) * period
            else:
                target = next_deadline
            if now < target:
                wait = target - now
                if input_sync and not fresh:
                    try:
                        select.select([fd], [], [], wait)
                    except (InterruptedError, ValueError, OSError):
                        pass
                else:
                    time.sleep(wait)
            if self._stop.is_set():
                break
            self._check_calibration()
            t0 = time.perf_counter()
            c0 = pclock() if pclock is not None else 0.0
            n = self.driver.poll()
            self.metrics.observe("poll", time.perf_counter() - t0)
            if pclock is not None:
                prof.add(LOOP_THREAD, STAGE_POLL, pclock() - c0)
            fresh = fresh or n > 0
            now = clock()
            if input_sync:
                due = now >= target or (fresh and now - last_tick >= 0.75 * period)
            else:
                due = now >= next_deadline
            if not due:
                continue
            self._emit(self._pose(now), now, fresh)
            self.driver.after_tick()
            fresh = False
            last_tick = now
            if not input_sync:
                next_deadline += period
                if clock() > next_deadline + period:  # fell behind by more than a tick: re-grid
                    self.metrics.inc("overruns")
                    next_deadline = clock() + period
            if self.failed or self._finished(now - start):
                break
            if self.cfg.status_every_s and now - last_status >= self.cfg.status_every_s:
                last_status = now
                self._log_status(now - start)

    def _input_live(self, now: float, period: float) -> bool:
        last = self.driver.last_arrival_s
        return last is not None and now - last < 2.0 * period

    def _run_virtual(self) -> None:
        period = 1.0 / self.cfg.rate_hz
        t_first = self.driver.first_time()
        if t_first is None:
            return
        self.t_origin = t_first
        k = 0
        prof = self.profile
        pclock = prof.clock if prof is not None else None
        while not self._stop.is_set():
            now = t_first + k * period
            t0 = time.perf_counter()
            c0 = pclock() if pclock is not None else 0.0
            n = self.driver.advance_to(now)
            self.metrics.observe("poll", time.perf_counter() - t0)
            if pclock is not None:
                prof.add(LOOP_THREAD, STAGE_POLL, pclock() - c0)
            self._emit(self._pose(now), now, n > 0, virtual=True)
            self.driver.after_tick()
            k += 1
            if self.failed or self._finished(now - t_first):
                break
            if self.driver.exhausted:
                t_last = self.driver.last_input_s
                if t_last is None or now >= t_last:
                    break

    def _finished(self, elapsed_s: float) -> bool:
        if self.cfg.duration_s is not None and elapsed_s >= self.cfg.duration_s:
            return True
        return self.driver.paced and self.driver.exhausted

    # -- one tick ----------------------------------------------------------------------------------

    def _pose(self, now: float) -> StreamOutput:
        prof = self.profile
        if prof is None:
            return self.driver.tick(now)
        c0 = prof.clock()
        out = self.driver.tick(now)
        prof.add(LOOP_THREAD, STAGE_POSE, prof.clock() - c0)
        return out

    def _emit(self, out: StreamOutput, now: float, fresh: bool, *, virtual: bool = False) -> None:
        pc = time.perf_counter
        prof = self.profile
        t_tick0 = pc()
        robot: dict[str, RobotCommand] = {}
        if self.pipelines:
            t0 = pc()
            for hand, pipe in self.pipelines.items():
                c0 = prof.clock() if prof is not None else 0.0
                robot[hand] = pipe.step(out.hands_aa, now - self.t_origin)
                if prof is not None:
                    prof.add(LOOP_THREAD, f"retarget {hand}", prof.clock() - c0)
            self.metrics.observe("retarget", pc() - t0)
        frame = NodeFrame(
            seq=self.seq,
            t_s=out.t_s - self.t_origin,
            arms_aa=out.arms_aa,
            hands_aa=out.hands_aa,
            robot=robot,
            status=out.status,
            t_in_s=out.t_in_s,
            unfamiliarity=out.unfamiliarity,
        )
        for s in self.sinks:
            t0 = pc()
            c0 = prof.clock() if prof is not None else 0.0
            try:
                s.write(frame)
            except Exception as e:  # noqa: BLE001 - an unrecoverable sink error stops the node safely
                self.failed = f"sink {s.name}: {e!r}"
                self.metrics.inc("sink_errors")
                log_event("sink_failed", logging.ERROR, sink=s.name, error=repr(e))
                return
            self.metrics.observe(f"sink.{s.name}", pc() - t0)
            if prof is not None:
                prof.add(LOOP_THREAD, f"sink {s.name}", prof.clock() - c0)
        done = pc()
        self.metrics.observe("tick", done - t_tick0)
        if fresh and out.t_in_s is not None and not virtual:
            self.metrics.observe("end_to_end", time.monotonic() - out.t_in_s)
        self.metrics.inc("frames_out")
        self.metrics.inc(f"status.{out.status}")
        self.seq += 1

    # -- reporting ---------------------------------------------------------------------------------

    def _log_status(self, elapsed_s: float) -> None:
        c = self.metrics.counters
        e2e = self.metrics.stages.get("end_to_end")
        extra = {}
        not_sent = self._commands_not_sent()
        if not_sent is not None:  # a servo hand's ticks without a command on the bus (unplugged, limp, overloaded)
            extra["commands_dropped"] = not_sent
        log_event(
            "status",
            elapsed_s=round(elapsed_s, 3),
            frames_in=c["frames_in"],
            frames_out=c["frames_out"],
            stalls=c["stalls"],
            dropped=self._dropped(),
            e2e_p99_ms=None if e2e is None else round(e2e.quantile(0.99) * 1e3, 3),
            ood=self._ood().get("unfamiliarity"),
            **extra,
        )

    def _commands_not_sent(self) -> int | None:
        """The ticks the servo sinks could not send a command for, all causes (their ``ticks_dropped``); None without
        a servo sink.  ``dropped`` counts the input frames refused, not these."""
        total = None
        for s in self._opened:
            try:
                d = s.metrics().get("ticks_dropped")
            except Exception:  # noqa: BLE001 - a status line never stops the node
                continue
            if isinstance(d, dict):
                total = (total or 0) + int(sum(d.values()))
        return total

    def _ood(self) -> dict[str, Any]:
        return self.driver.ood_summary()

    def _rejected(self) -> dict[str, int]:
        out: collections.Counter = collections.Counter()
        out.update(self.driver.counters().get("rejected", {}))
        for k, v in self.metrics.counters.items():
            if k.startswith("rejected."):
                out[k[len("rejected.") :]] += v
        return dict(sorted(out.items()))

    def _dropped(self) -> int:
        return int(sum(self._rejected().values()))

    def metrics_dict(self) -> dict[str, Any]:
        c = self.metrics.counters
        wall = max(1e-9, (self._wall[1] or time.monotonic()) - self._wall[0])
        cpu = (self._cpu[1] or time.process_time()) - self._cpu[0]
        rss_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        robot = {}
        for hand, pipe in self.pipelines.items():
            robot[hand] = pipe.metrics()
        return {
            "frames_in": int(c["frames_in"]),
            "frames_out": int(c["frames_out"]),
            "dropped": self._dropped(),
            "stalls": int(c["stalls"]),
            "rejected": self._rejected(),
            "latency": self.metrics.latency_dict(),
            "counters": {k: int(v) for k, v in sorted(c.items())},
            "source": self.driver.counters(),
            "sinks": {s.name: _safe_metrics(s) for s in self.sinks},
            "robot": robot,
            "ood": self._ood(),
            "driver": self.driver.kind,
            "paced": self.driver.paced,
            "rate_hz": self.cfg.rate_hz,
            "sync": self.cfg.sync,
            "wall_s": round(wall, 3),
            "cpu_s": round(cpu, 3),
            "cpu_share_of_one_core": round(cpu / wall, 4),
            "max_rss_mb": round(rss_kb / 1024.0, 1),
            "pid": os.getpid(),
            "failed": self.failed,
            **({"profile": self.profile.as_dict()} if self.profile is not None else {}),
        }


def sink_hands(sink: Sink) -> list[str]:
    """Hand profiles a sink consumes: its ``hands`` list if it has one (multi-hand sinks), else ``hand``."""
    if sink.hands:
        return [str(h) for h in sink.hands]
    return [] if sink.hand is None else [sink.hand]


def sink_hand_profiles(sink: Sink) -> list[tuple[str, Any]]:
    """``(hand, HandProfile)`` for each of :func:`sink_hands`: the profile the sink loaded (``sink.hand_profiles``,
    or ``sink.profile`` of that name: a file given by path stays that file), else the one of that name in ``hw/``."""
    from b2h_robot.profiles import HandProfile, load_hand_profile

    loaded = dict(getattr(sink, "hand_profiles", None) or {})
    own = getattr(sink, "profile", None)
    if isinstance(own, HandProfile):
        loaded.setdefault(own.name, own)
    out = []
    for h in sink_hands(sink):
        prof = loaded.get(h)
        out.append((h, prof if isinstance(prof, HandProfile) else load_hand_profile(h)))
    return out


def _safe_metrics(sink: Sink) -> dict[str, Any]:
    try:
        m = sink.metrics()
    except Exception as e:  # noqa: BLE001
        return {"error": repr(e)}
    return m if isinstance(m, dict) else {"value": m}
