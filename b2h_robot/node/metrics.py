"""Counters and latency histograms of the node, with bounded memory (log-spaced buckets)."""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

__all__ = ["LatencyHistogram", "NodeMetrics", "OodTally", "ood_prior_status"]


class LatencyHistogram:
    """Durations in seconds in log-spaced buckets (``per_decade`` per factor of 10, 1 us .. 100 s).

    Quantiles are read from the bucket boundaries (geometric bucket centre), so their relative
    resolution is ``10 ** (1 / per_decade)`` (about 6% at the default 40); exact min, max and mean.
    """

    def __init__(self, lo_s: float = 1e-6, hi_s: float = 100.0, per_decade: int = 40) -> None:
        self.lo_s, self.per_decade = lo_s, per_decade
        self.n_buckets = int(math.ceil(math.log10(hi_s / lo_s) * per_decade)) + 2
        self.counts = [0] * self.n_buckets
        self.count = 0
        self.sum_s = 0.0
        self.min_s = math.inf
        self.max_s = 0.0

    def observe(self, seconds: float) -> None:
        if not math.isfinite(seconds):
            return
        s = max(seconds, 0.0)
        if s < self.lo_s:
            b = 0
        else:
            b = min(self.n_buckets - 1, 1 + int(math.log10(s / self.lo_s) * self.per_decade))
        self.counts[b] += 1
        self.count += 1
        self.sum_s += s
        self.min_s = min(self.min_s, s)
        self.max_s = max(self.max_s, s)

    def quantile(self, q: float) -> float:
        """The q-quantile (0..1) in seconds; NaN when empty."""
        if self.count == 0:
            return math.nan
        rank = q * (self.count - 1)
        acc = 0
        for b, c in enumerate(self.counts):
            acc += c
            if acc > rank:
                if b == 0:
                    return self.lo_s / 2
                centre = self.lo_s * 10 ** ((b - 0.5) / self.per_decade)
                return min(max(centre, self.min_s), self.max_s)
        return self.max_s

    def as_dict(self) -> dict[str, Any]:
        if self.count == 0:
            return {"count": 0}
        ms = 1e3
        return {
            "count": self.count,
            "p50_ms": round(self.quantile(0.50) * ms, 4),
            "p90_ms": round(self.quantile(0.90) * ms, 4),
            "p99_ms": round(self.quantile(0.99) * ms, 4),
            "mean_ms": round(self.sum_s / self.count * ms, 4),
            "min_ms": round(self.min_s * ms, 4),
            "max_ms": round(self.max_s * ms, 4),
        }


class NodeMetrics:
    """Named counters and per-stage latency histograms."""

    def __init__(self) -> None:
        self.counters: Counter = Counter()
        self.stages: dict[str, LatencyHistogram] = {}

    def inc(self, name: str, n: int = 1) -> None:
        self.counters[name] += n

    def observe(self, stage: str, seconds: float) -> None:
        h = self.stages.get(stage)
        if h is None:
            h = self.stages[stage] = LatencyHistogram()
        h.observe(seconds)

    def latency_dict(self) -> dict[str, Any]:
        return {k: h.as_dict() for k, h in sorted(self.stages.items())}


class OodTally:
    """The out-of-distribution prior's per-tick easing weights, summarised for ``--metrics-out``'s ``ood`` object.

    ``eased_threshold``: a tick counts as eased above it (:data:`b2h_robot.model.ood.EASED_THRESHOLD`).
    """

    def __init__(self, eased_threshold: float, initial: float = 0.0) -> None:
        self.eased_threshold = float(eased_threshold)
        self.current = float(initial)
        self.total = 0.0
        self.peak = 0.0
        self.ticks = 0
        self.eased = 0

    def observe(self, u: float) -> None:
        """One live tick eased by ``u`` (0..1)."""
        self.current = u
        self.total += u
        self.peak = max(self.peak, u)
        self.ticks += 1
        self.eased += u > self.eased_threshold

    def summary(self, enabled: bool, status: str) -> dict[str, Any]:
        n = self.ticks
        return {
            "enabled": enabled,
            "status": status,
            "unfamiliarity": round(self.current, 4),
            "easing": self.current > self.eased_threshold,
            "mean": round(self.total / n, 4) if n else None,
            "max": round(self.peak, 4),
            "live_ticks": n,
            "eased_ticks": self.eased,
            "eased_share": round(self.eased / n, 4) if n else None,
        }


def ood_prior_status(generator: object, switched_on: bool) -> str:
    """The prior's status line: "off: switched off ..." when the config turned it off, else the generator's own
    (``HandGenerator.ood_status``: "on: fitted on ..." or "off: why"); "on" / "off" for a generator without one."""
    if not switched_on:
        return "off: switched off (stream.ood_prior = false)"
    own = getattr(generator, "ood_status", None)
    if own:
        return str(own)
    return "on" if getattr(generator, "ood", None) is not None else "off: the generator has no b2h.ood statistics"
