"""Planned mode: a whole arm trajectory known in advance, full-context hands, played in sync.

A robot's own gesture plan (or any recorded motion) is resampled to the model's fps, run through
``HandGenerator.predict_long`` (overlapping windows blended, every frame sees past *and* future
context), and then sampled at any time with slerp, so the hands play exactly in step with the arms.
"""

from __future__ import annotations

import numpy as np

from b2h_robot.node.metrics import ood_prior_status
from b2h_robot.node.stream import ArmHistory
from b2h_robot.skeleton.joints import N_ARM, N_HAND
from b2h_robot.skeleton.rotations import aa_to_quat, check_finite, quat_slerp, quat_to_aa

__all__ = ["PlannedMotion"]


class PlannedMotion:
    """Arms and hands at ``fps`` from t = 0; :meth:`sample` interpolates, clamped to the ends."""

    def __init__(
        self, arms_aa: np.ndarray, hands_aa: np.ndarray, fps: float, unfamiliarity: np.ndarray | None = None,
        ood_status: str = "off: the trajectory's hands were given",
    ) -> None:
        arms = check_finite(arms_aa, "arms_aa")
        hands = check_finite(hands_aa, "hands_aa")
        if arms.ndim != 3 or arms.shape[1:] != (N_ARM, 3) or arms.shape[0] < 1:
            raise ValueError(f"arms_aa: expected shape (T>=1, {N_ARM}, 3), got {arms.shape}")
        if hands.shape != (arms.shape[0], 2, N_HAND, 3):
            raise ValueError(f"hands_aa: expected shape {(arms.shape[0], 2, N_HAND, 3)}, got {hands.shape}")
        if not np.isfinite(fps) or fps <= 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.fps = float(fps)
        self.arms_q = aa_to_quat(arms)
        self.hands_q = aa_to_quat(hands)
        self.n_frames = arms.shape[0]
        # per-frame OOD easing weight the hands were eased by (None: prior off or unavailable)
        self.unfamiliarity = None if unfamiliarity is None else np.asarray(unfamiliarity, dtype=np.float64)
        if self.unfamiliarity is not None and self.unfamiliarity.shape != (self.n_frames,):
            raise ValueError(f"unfamiliarity: expected shape ({self.n_frames},), got {self.unfamiliarity.shape}")
        #: the prior's status as ``--metrics-out`` reports it: "on", or "off: why"
        self.ood_status = str(ood_status)

    @classmethod
    def from_generator(cls, arms_aa: np.ndarray, fps: float, generator, *, ood_prior: bool = True) -> PlannedMotion:
        """Resample ``arms_aa`` (T, 6, 3) at ``fps`` to the model's fps and run the full-context model.

        ``ood_prior``: ``predict_long``'s out-of-distribution prior (on by default; a no-op for a
        model without ``b2h.ood``).
        """
        arms = check_finite(arms_aa, "arms_aa")
        if arms.ndim != 3 or arms.shape[1:] != (N_ARM, 3) or arms.shape[0] < 1:
            raise ValueError(f"arms_aa: expected shape (T>=1, {N_ARM}, 3), got {arms.shape}")
        gfps = float(generator.fps)
        if abs(fps - gfps) > 1e-9:
            hist = ArmHistory(max(2, arms.shape[0]), keep_s=np.inf)
            for i, q in enumerate(aa_to_quat(arms)):
                hist.append(i / fps, q)
            n = max(1, int(np.floor((arms.shape[0] - 1) / fps * gfps)) + 1)
            arms = quat_to_aa(hist.resample(np.arange(n) / gfps))
        hands = np.asarray(generator.predict_long(arms, ood_prior=ood_prior), dtype=np.float64)
        has_ood = getattr(generator, "ood", None) is not None
        u = generator.frame_unfamiliarity(arms) if ood_prior and has_ood else None
        return cls(arms, hands, gfps, u, ood_prior_status(generator, ood_prior))

    @property
    def duration_s(self) -> float:
        return (self.n_frames - 1) / self.fps

    def unfamiliarity_at(self, t_s: float) -> float:
        """The OOD easing weight of the frame nearest ``t_s`` (0 when the prior was off)."""
        if self.unfamiliarity is None:
            return 0.0
        i = int(round(min(max(t_s * self.fps, 0.0), self.n_frames - 1.0)))
        return float(self.unfamiliarity[i])

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """``(arms_aa (6, 3), hands_aa (2, 16, 3))`` at clip time ``t_s`` (clamped to the clip)."""
        f = min(max(t_s * self.fps, 0.0), self.n_frames - 1.0)
        i0 = min(int(f), max(self.n_frames - 2, 0))
        u = f - i0
        if self.n_frames == 1 or u <= 1e-9:
            return quat_to_aa(self.arms_q[i0]), quat_to_aa(self.hands_q[i0])
        return (
            quat_to_aa(quat_slerp(self.arms_q[i0], self.arms_q[i0 + 1], u)),
            quat_to_aa(quat_slerp(self.hands_q[i0], self.hands_q[i0 + 1], u)),
        )
