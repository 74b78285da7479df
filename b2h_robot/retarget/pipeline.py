"""``HandPipeline``: canonical human hands in, one safe robot-hand command out.

    pipe = HandPipeline("leap_right")            # or a HandProfile
    cmd = pipe.step(hands_aa, t_s)               # hands_aa (2, 16, 3): left, right; takes the profile's side
    cmd = pipe.rest_command(t_s)                 # ease toward the rest pose (faults, shutdown)

The retargeting method comes from the profile (``retarget.method``) unless ``method=`` overrides it.
Every output passes :class:`~b2h_robot.retarget.safety.SafetyStage`; a non-finite input, or a retargeting
failure, holds the last good command (counted in :meth:`metrics`).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.common.paths import same_file
from b2h_robot.profiles.hand import RETARGET_METHODS, HandProfile, load_hand_profile
from b2h_robot.retarget.base import Retargeter
from b2h_robot.retarget.command import RobotCommand
from b2h_robot.retarget.joint_space import JointSpaceRetargeter
from b2h_robot.retarget.safety import SafetyStage
from b2h_robot.skeleton.joints import N_HAND


def make_retargeter(profile: HandProfile, method: str | None = None) -> Retargeter:
    """The profile's retargeter (:class:`~b2h_robot.retarget.base.Retargeter`)."""
    method = method or profile.retarget.method
    if method not in RETARGET_METHODS:
        raise ValueError(f"retarget method: expected one of {RETARGET_METHODS}, got {method!r}")
    if method == "joint_space":
        return JointSpaceRetargeter(profile)
    from b2h_robot.retarget.keypoint import KeypointRetargeter

    return KeypointRetargeter(profile)


def same_hand_profile(a: HandProfile, b: HandProfile) -> bool:
    """Whether two loaded profiles are one: the same file (however its path is spelled) or files of the same text.
    Two different files with one ``hand.name`` would meet under one name in ``NodeFrame.robot``."""
    pa, pb = Path(a.source_path), Path(b.source_path)
    if same_file(pa, pb):  # through any spelling, link or hard link
        return True
    try:
        return pa.read_bytes() == pb.read_bytes()
    except OSError:
        return False


def check_one_profile_per_name(profiles: list[tuple[str, HandProfile]]) -> dict[str, HandProfile]:
    """``(who, profile)`` pairs (``who``: the sink or URI that loaded it) -> one profile per name; two different
    profiles under one name are refused naming both files and both users."""
    out: dict[str, HandProfile] = {}
    who_of: dict[str, str] = {}
    for who, prof in profiles:
        seen = out.get(prof.name)
        if seen is None:
            out[prof.name], who_of[prof.name] = prof, who
        elif not same_hand_profile(seen, prof):
            raise ValueError(f"hand profile {prof.name!r}: {who!r} loads {prof.source_path}, {who_of[prof.name]!r} "
                             f"loads {seen.source_path}, a different profile of the same name; give one file per "
                             "hand name (rename one: hand.name and its file name)")  # fmt: skip
    return out


class HandPipeline:
    """Retargeting + safety for one robot hand."""

    def __init__(self, profile: HandProfile | str, *, method: str | None = None, max_dt_s: float = 0.1):
        self.profile = profile if isinstance(profile, HandProfile) else load_hand_profile(profile)
        self.method = method or self.profile.retarget.method
        self.retargeter: Retargeter = make_retargeter(self.profile, self.method)
        self.safety = SafetyStage(self.profile, max_dt_s=max_dt_s)
        self.input_rejected = 0  # frames whose human pose was non-finite
        self.retarget_failed = 0  # frames where the retargeter raised a numerical error
        self._retarget_s_total = 0.0
        self._frames = 0

    @property
    def side_index(self) -> int:
        return self.profile.side_index

    def reset(self) -> None:
        """Start over: the next command ramps from rest again, the warm start is dropped."""
        self.safety.reset()
        self.retargeter.reset()

    def start_from(self, q_rad: np.ndarray, t_s: float) -> RobotCommand:
        """Ramp from a measured pose (servo present positions through ``joints_from_ticks``) instead of rest."""
        q = self.safety.start_from(q_rad, t_s)
        return RobotCommand(hand=self.profile.name, joint_names=self.profile.joint_names, q_rad=q, t_s=float(t_s))

    def retarget(self, hand_aa: np.ndarray) -> np.ndarray:
        """Raw joint targets for one human hand ``(16, 3)`` of this profile's side (no safety stage)."""
        return np.asarray(self.retargeter(hand_aa), dtype=np.float64)

    def step(self, hands_aa: np.ndarray, t_s: float) -> RobotCommand:
        """Retarget this profile's hand of ``hands_aa (2, 16, 3)`` and pass it through the safety stage."""
        hands = np.asarray(hands_aa, dtype=np.float64)
        if hands.shape != (2, N_HAND, 3):
            raise ValueError(f"hands_aa: expected shape (2, {N_HAND}, 3) (left, right), got {hands.shape}")
        hand = hands[self.side_index]
        target: np.ndarray
        if not np.all(np.isfinite(hand)):
            self.input_rejected += 1
            target = np.full(self.profile.n_joints, np.nan)
        else:
            t0 = time.perf_counter()
            try:
                target = self.retarget(hand)
            except (FloatingPointError, np.linalg.LinAlgError, ValueError):
                self.retarget_failed += 1
                target = np.full(self.profile.n_joints, np.nan)
                self.retargeter.reset()
            self._retarget_s_total += time.perf_counter() - t0
            self._frames += 1
        q = self.safety.apply(target, t_s)
        return RobotCommand(hand=self.profile.name, joint_names=self.profile.joint_names, q_rad=q, t_s=float(t_s))

    def rest_command(self, t_s: float) -> RobotCommand:
        """The command that moves toward the rest pose (velocity-capped like any other command)."""
        q = self.safety.apply(self.profile.rest_rad, t_s)
        return RobotCommand(hand=self.profile.name, joint_names=self.profile.joint_names, q_rad=q, t_s=float(t_s))

    def metrics(self) -> dict[str, Any]:
        c = self.safety.counters
        return {
            "hand": self.profile.name,
            "method": self.method,
            "commands": c.commands,
            "non_finite_held": c.non_finite,
            "clamped": c.clamped,
            "rate_limited": c.rate_limited,
            "bad_clock": c.bad_clock,
            "input_rejected": self.input_rejected,
            "retarget_failed": self.retarget_failed,
            "retarget_mean_ms": 1e3 * self._retarget_s_total / self._frames if self._frames else None,
        }
