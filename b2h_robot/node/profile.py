"""Per-stage CPU accounting of a running node (``b2h-robot run --profile``).

Each stage of a tick is timed with its thread's CPU clock (``time.thread_time``: CPU seconds of the
calling thread only, so waiting for input, for the GIL or for a core does not count), on the loop
thread (drain and decode, the tick's pose, retargeting per hand, every sink, the window hand-off) and
on the inference worker (the model's input conversion, the network, the output conversion).  The
rest of each thread's CPU time is its own row (the loop: waiting in ``select``, scheduling, metrics;
the worker: queue hand-over and wake-ups), and the process's CPU time beyond both threads (other
threads of onnxruntime, MuJoCo, a viewer) is another, so the rows add up to the process's CPU share.

The table is what someone on a small board needs to see what costs what there:
:meth:`StageProfile.table` (markdown) and :meth:`StageProfile.as_dict` (JSON).
"""

from __future__ import annotations

import os
import platform
import threading
import time
from dataclasses import dataclass
from typing import Any

__all__ = ["StageProfile", "StageRow", "LOOP_THREAD", "WORKER_THREAD", "machine_summary"]

LOOP_THREAD = "loop"
WORKER_THREAD = "worker"


def machine_summary(cpuinfo: str = "/proc/cpuinfo") -> dict[str, Any]:
    """What the figures were measured on: CPU model, logical CPUs, architecture, vector extensions, load.

    The same node costs differently on different CPUs (docs/performance.md measures it on two), so a
    profile says where it was taken.  The CPU model comes from ``/proc/cpuinfo`` where there is one
    (Linux; ``model name``, or ``Model`` / ``Hardware`` on ARM boards), else ``platform.processor()``."""
    info: dict[str, str] = {}
    try:
        with open(cpuinfo, encoding="utf-8", errors="replace") as f:
            for line in f:
                key, sep, value = line.partition(":")
                key = key.strip()
                if sep and key not in info:
                    info[key] = value.strip()
    except OSError:
        pass
    flags = set(info.get("flags", info.get("Features", "")).split())
    vector = [x for x in ("avx512f", "avx2", "asimd", "neon", "sve") if x in flags]
    try:
        load: list[float] | None = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {
        "cpu": info.get("model name") or info.get("Model") or info.get("Hardware") or platform.processor() or "unknown",
        "logical_cpus": os.cpu_count(),
        "arch": platform.machine(),
        "vector": vector,
        "load_avg": load,
    }


@dataclass(frozen=True)
class StageRow:
    thread: str
    stage: str
    calls: int
    cpu_s: float

    def per_call_ms(self) -> float | None:
        return 1e3 * self.cpu_s / self.calls if self.calls else None


class StageProfile:
    """CPU seconds and call counts per (thread, stage); thread totals from :meth:`thread_start` / ``thread_stop``."""

    def __init__(self) -> None:
        self.clock = time.thread_time
        self._cpu_s: dict[tuple[str, str], float] = {}
        self._calls: dict[tuple[str, str], int] = {}
        self._thread_t0: dict[str, float] = {}
        self._thread_cpu_s: dict[str, float] = {}
        self._lock = threading.Lock()
        self._process_t0: float | None = None
        self._wall_t0: float | None = None
        self.process_cpu_s = 0.0
        self.wall_s = 0.0
        self.ticks = 0
        #: :func:`machine_summary` at :meth:`stop` (at the first report if the profile was never stopped)
        self.machine: dict[str, Any] = {}

    # -- recording (hot path: one dict update per stage) --------------------------------------------

    def add(self, thread: str, stage: str, cpu_s: float) -> None:
        key = (thread, stage)
        self._cpu_s[key] = self._cpu_s.get(key, 0.0) + cpu_s
        self._calls[key] = self._calls.get(key, 0) + 1

    def thread_start(self, thread: str) -> None:
        """Called on the thread itself when it starts its work."""
        self._thread_t0[thread] = self.clock()

    def thread_stop(self, thread: str) -> None:
        """Called on the thread itself when it ends (totals accumulate over restarts)."""
        t0 = self._thread_t0.pop(thread, None)
        if t0 is not None:
            with self._lock:
                self._thread_cpu_s[thread] = self._thread_cpu_s.get(thread, 0.0) + self.clock() - t0

    def start(self) -> None:
        """Process CPU and wall clocks start (the node's run)."""
        self._process_t0 = time.process_time()
        self._wall_t0 = time.monotonic()

    def stop(self, ticks: int) -> None:
        if self._process_t0 is not None and self._wall_t0 is not None:
            self.process_cpu_s = time.process_time() - self._process_t0
            self.wall_s = time.monotonic() - self._wall_t0
        self.ticks = int(ticks)
        self.machine = machine_summary()

    # -- report -------------------------------------------------------------------------------------

    def rows(self) -> list[StageRow]:
        """Stage rows, then per thread the rest of its CPU time, then the process's other threads."""
        out: list[StageRow] = []
        accounted: dict[str, float] = {}
        for (thread, stage), cpu in self._cpu_s.items():
            out.append(StageRow(thread, stage, self._calls[(thread, stage)], cpu))
            accounted[thread] = accounted.get(thread, 0.0) + cpu
        rest_names = {LOOP_THREAD: "rest of the loop (select, scheduling, metrics)",
                      WORKER_THREAD: "rest of the worker (hand-over, wake-ups)"}  # fmt: skip
        threads_total = 0.0
        for thread, total in self._thread_cpu_s.items():
            threads_total += total
            rest = max(0.0, total - accounted.get(thread, 0.0))
            out.append(StageRow(thread, rest_names.get(thread, "rest"), 0, rest))
        if self.process_cpu_s:
            out.append(StageRow("process", "other threads", 0,
                                max(0.0, self.process_cpu_s - threads_total)))  # fmt: skip
        return out

    def as_dict(self) -> dict[str, Any]:
        wall = max(self.wall_s, 1e-9)
        ticks = max(self.ticks, 1)
        if not self.machine:
            self.machine = machine_summary()
        return {
            "machine": self.machine,
            "wall_s": round(self.wall_s, 3),
            "ticks": self.ticks,
            "process_cpu_s": round(self.process_cpu_s, 4),
            "process_share_of_one_core": round(self.process_cpu_s / wall, 4),
            "stages": [
                {
                    "thread": r.thread,
                    "stage": r.stage,
                    "calls": r.calls,
                    "cpu_s": round(r.cpu_s, 5),
                    "per_call_ms": None if r.per_call_ms() is None else round(r.per_call_ms(), 4),
                    "per_tick_ms": round(1e3 * r.cpu_s / ticks, 4),
                    "share_of_one_core": round(r.cpu_s / wall, 5),
                }
                for r in self.rows()
            ],
        }

    def table(self) -> str:
        """A markdown table: thread, stage, calls per second, CPU per call, CPU per tick, share of one core."""
        d = self.as_dict()
        wall = max(self.wall_s, 1e-9)
        m = d["machine"]
        load = "" if m["load_avg"] is None else f", load {m['load_avg'][0]:g} at the end"
        vector = f" ({', '.join(m['vector'])})" if m["vector"] else ""
        lines = [
            f"node CPU by stage: {d['ticks']} ticks in {d['wall_s']:.1f} s, process "
            f"{100 * d['process_share_of_one_core']:.1f}% of one core (thread CPU time; waiting excluded)",
            f"machine: {m['cpu']}{vector}, {m['logical_cpus']} logical CPUs, {m['arch']}{load}",
            "",
            "| thread | stage | calls/s | CPU ms per call | CPU ms per tick | share of one core |",
            "|---|---|---|---|---|---|",
        ]
        for s in d["stages"]:
            per_call = "" if s["per_call_ms"] is None else f"{s['per_call_ms']:.3f}"
            rate = f"{s['calls'] / wall:.1f}" if s["calls"] else ""
            lines.append(f"| {s['thread']} | {s['stage']} | {rate} | {per_call} | {s['per_tick_ms']:.3f} | "
                         f"{100 * s['share_of_one_core']:.2f}% |")  # fmt: skip
        total = sum(s["cpu_s"] for s in d["stages"])
        lines.append(f"| | total | | | {1e3 * total / max(d['ticks'], 1):.3f} | {100 * total / wall:.2f}% |")
        return "\n".join(lines) + "\n"
