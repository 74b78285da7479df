"""The safety stage: the last thing every robot-hand command passes, whatever produced it.

Guarantees, for every finite or non-finite input and any clock value (property-tested in
``tests/test_safety.py`` for every shipped profile):

* the output is finite and within the profile's limits shrunk by ``limit_margin_rad``;
* between two outputs, each joint moves at most ``velocity_cap_rad_s * dt`` where ``dt`` is the time
  between the two calls' ``t_s``: the time each command goes out (the node passes its tick time, never
  a pose's time stamp, which advances at the source's rate); a clock that stands still or runs
  backwards, or a non-finite
  ``t_s``, gives ``dt = 0``: the command holds), with ``dt`` also capped at ``max_dt_s`` so a stall
  of the loop does not license a jump;
* the first output is the rest pose (or the measured pose given to :meth:`SafetyStage.start_from`), so
  the hand ramps from there to the first target;
* a non-finite target value holds that joint's last good command (and is counted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from b2h_robot.profiles.hand import HandProfile


@dataclass
class SafetyCounters:
    """How often the safety stage had to intervene (per call, not per joint)."""

    commands: int = 0
    non_finite: int = 0  # calls with at least one non-finite target value (those joints held)
    clamped: int = 0  # calls where a target was outside the safe limits
    rate_limited: int = 0  # calls where the velocity cap shortened a move
    bad_clock: int = 0  # calls whose t_s was non-finite or earlier than the previous call's


class SafetyStage:
    """Clamp, rate-limit and sanitise joint commands for one hand profile."""

    def __init__(self, profile: HandProfile, *, max_dt_s: float = 0.1):
        if not (max_dt_s > 0 and math.isfinite(max_dt_s)):
            raise ValueError(f"max_dt_s: expected a positive finite number of seconds, got {max_dt_s!r}")
        self.profile = profile
        self.max_dt_s = float(max_dt_s)
        self._lo = profile.safe_lower_rad.copy()
        self._hi = profile.safe_upper_rad.copy()
        self._cap = profile.velocity_cap_rad_s.copy()
        self._rest = np.clip(profile.rest_rad, self._lo, self._hi)
        self.counters = SafetyCounters()
        self.reset()

    def reset(self) -> None:
        """Forget the last command: the next output is the rest pose again."""
        self._last: np.ndarray | None = None
        self._last_t: float | None = None

    def start_from(self, q_rad: np.ndarray, t_s: float) -> np.ndarray:
        """Start from a measured pose (e.g. servo present positions) instead of the rest pose.

        The pose is clamped into the safe limits (non-finite values take the rest value); later commands
        ramp from it at the velocity caps.  Returns the pose the stage now holds.
        """
        q = np.array(q_rad, dtype=np.float64, copy=True).reshape(-1)
        if q.shape != (self.profile.n_joints,):
            raise ValueError(f"{self.profile.name}: start pose has {q.size} values, expected {self.profile.n_joints}")
        q = np.where(np.isfinite(q), q, self._rest)
        self._last = np.clip(q, self._lo, self._hi)
        t = float(t_s)
        self._last_t = t if math.isfinite(t) else None
        return self._last.copy()

    @property
    def last_command(self) -> np.ndarray | None:
        return None if self._last is None else self._last.copy()

    def apply(self, q_rad: np.ndarray, t_s: float) -> np.ndarray:
        """Return the safe command for target ``q_rad`` (joint order) at node time ``t_s`` (seconds)."""
        n = self.profile.n_joints
        try:
            target = np.array(q_rad, dtype=np.float64, copy=True).reshape(-1)
        except (TypeError, ValueError, OverflowError):
            target = np.full(n, np.nan)
        if target.shape != (n,):
            raise ValueError(f"{self.profile.name}: command has {target.size} values, expected {n} (joint order)")
        self.counters.commands += 1
        try:
            t = float(t_s)
        except (TypeError, ValueError, OverflowError):
            t = math.nan
        if self._last is None:
            self._last = self._rest.copy()
            self._last_t = t if math.isfinite(t) else None
            out = self._last.copy()
            # the first call only establishes the rest pose; its target is still checked and counted
            self._count(target)
            return out
        if not math.isfinite(t) or (self._last_t is not None and t < self._last_t):
            self.counters.bad_clock += 1
            dt = 0.0
        elif self._last_t is None:
            dt = 0.0
        else:
            dt = min(t - self._last_t, self.max_dt_s)
        if math.isfinite(t) and (self._last_t is None or t > self._last_t):
            self._last_t = t
        target = self._count(target)
        step = self._cap * dt
        delta = target - self._last
        # np.clip, bit for bit (finite values and bounds), without its Python-level dispatch: this runs
        # every tick for every hand
        limited = np.minimum(np.maximum(delta, -step), step)
        if (limited != delta).any():
            self.counters.rate_limited += 1
        out = np.minimum(np.maximum(self._last + limited, self._lo), self._hi)
        self._last = out
        return out.copy()

    def _count(self, target: np.ndarray) -> np.ndarray:
        bad = ~np.isfinite(target)
        if bad.any():
            self.counters.non_finite += 1
            target = np.where(bad, self._last, target)
        clipped = np.minimum(np.maximum(target, self._lo), self._hi)  # np.clip of finite values, bit for bit
        if (clipped != target).any():
            self.counters.clamped += 1
        return clipped
