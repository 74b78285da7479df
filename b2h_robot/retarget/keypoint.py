"""Keypoint retargeting for high-DoF hands (LEAP): robot finger vectors matched to the human's.

For each finger the hand has (``profile.sim.fingers``), two vectors are matched:

* palm -> tip: robot ``sim.origin_site`` (LEAP: the ``wrist`` site at the wrist end of the palm; default
  ``palm``) to ``<finger>_tip`` against human wrist -> fingertip keypoint;
* base -> tip: robot ``<finger>_base`` to ``<finger>_tip`` against the human MCP (thumb: CMC) -> tip.

Human vectors are expressed in a hand frame estimated from the palm keypoints (long axis wrist ->
centre of the four finger MCPs, across axis little-finger MCP -> index MCP), so the result does not
depend on how the keypoints' frame is oriented; the robot's frame is built the same way from its sites at
the straight-finger pose (origin -> centre of the finger bases, last finger base -> index base).
Human vectors are multiplied by the profile's ``retarget.keypoint.scale`` and, with
``normalize_lengths`` (the default), each also by the ratio of the robot's straight-finger length of that
vector to the human's flat-hand length, so that proportions that differ between the hands (LEAP: short
palm, long fingers) do not bend the fingers.

The cost per frame, over joint angles ``q`` within the profile's limits (minus the safety margin):

    E(q) = sum_v w_v |x_v(q) - s_v * R_v t_v|^2 + smooth_weight * |q - q_prev|^2 + sum_j mu_j (q_j - q_js_j)^2

is minimised by a few projected Levenberg-Marquardt (damped Gauss-Newton) steps (normal equations solved by
Cholesky), with site positions from MuJoCo's ``mj_kinematics`` on ``sim/<profile>.xml`` and their analytic
Jacobians (:class:`~b2h_robot.retarget.kinematics.MjcfHandKinematics`), a warm
start from the previous solution (the first frame starts from the joint-space map and iterates longer),
``q_prev`` the previous solution (the temporal regulariser), ``q_js`` the joint-space map's answer (a
weak anatomical prior, ``mu_j = prior_weight`` plus ``abduction_prior_weight`` on the non-thumb
abduction joints, which otherwise splay curled fingers), and ``R_v`` the rest calibration
(``rest_calibration``): per non-thumb vector, the rotation that takes the flat human hand's direction onto
the straight robot finger's, so a flat hand maps to straight, closed fingers despite the different finger
spacing (identity when off: raw direction matching, what the fingertip-direction metric measures).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from b2h_robot.profiles.hand import HandProfile
from b2h_robot.resources import resource_path
from b2h_robot.retarget.kinematics import MjcfHandKinematics, import_mujoco
from b2h_robot.skeleton.hand import fingertips_from_rotations, hand_fk
from b2h_robot.skeleton.joints import FINGERS, KEYPOINTS, N_HAND, N_KEYPOINTS
from b2h_robot.skeleton.rotations import aa_to_matrix, check_finite, finite_aa_to_matrix, frame_from_unit_columns

#: human keypoint index of each finger's tip and base (MCP; thumb: CMC)
TIP_KP = {f: KEYPOINTS.index(f"{f}_tip") for f in FINGERS}
BASE_KP = {f: KEYPOINTS.index("thumb_cmc" if f == "thumb" else f"{f}_mcp") for f in FINGERS}
_WRIST = KEYPOINTS.index("wrist")
_MCPS = [KEYPOINTS.index(f"{f}_mcp") for f in ("index", "middle", "ring", "pinky")]
#: smallest Cholesky pivot (MuJoCo's mjMINVAL); reached only by a singular system (damping = 0, no prior)
_MIN_PIVOT = 1e-15


def hand_frame(long_axis: np.ndarray, across: np.ndarray) -> np.ndarray:
    """Orthonormal frame ``(..., 3, 3)``, columns (long, across, long x across), from two palm directions."""
    e1 = long_axis / np.sqrt(np.add.reduce(long_axis * long_axis, axis=-1, keepdims=True))  # np.linalg.norm
    a = across - np.add.reduce(across * e1, axis=-1, keepdims=True) * e1
    return frame_from_unit_columns(e1, a / np.sqrt(np.add.reduce(a * a, axis=-1, keepdims=True)))


def human_hand_frame(kp: np.ndarray) -> np.ndarray:
    """Hand frame ``(..., 3, 3)`` from 21 keypoints ``(..., 21, 3)`` (MediaPipe order).

    Long axis: wrist -> centre of the four finger MCPs; across: little-finger MCP -> index MCP.
    """
    mcps = kp[..., _MCPS, :]
    return hand_frame(mcps.mean(axis=-2) - kp[..., _WRIST, :], mcps[..., 0, :] - mcps[..., -1, :])


class KeypointRetargeter:
    """``q_rad = retargeter(hand_aa)``; ``retarget_keypoints(kp)`` for raw 21-point hands."""

    def __init__(self, profile: HandProfile, *, mjcf_path: str | Path | None = None, first_iterations: int = 25):
        if profile.sim.mjcf is None and mjcf_path is None:
            raise ValueError(f"{profile.name}: keypoint retargeting needs sim.mjcf in the profile")
        self.profile = profile
        self.settings = s = profile.retarget.keypoint
        fingers = tuple(f for f in FINGERS if f in profile.sim.fingers)
        for f in ("index", "middle", "ring"):
            if f not in fingers:
                raise ValueError(f"{profile.name}: keypoint retargeting needs the {f} finger (sim.fingers)")
        self.fingers = fingers
        nf = len(fingers)
        sites = (profile.sim.origin_site,) + tuple(f"{f}_tip" for f in fingers) + tuple(f"{f}_base" for f in fingers)
        path = Path(mjcf_path) if mjcf_path is not None else resource_path("sim", profile.sim.mjcf)
        self.kin = MjcfHandKinematics(path, profile.joint_names, sites)
        self._mj = import_mujoco()
        # the profile bounds the solution, never the model's own ranges (docs/hands.md)
        self.lower_rad = profile.safe_lower_rad.copy()
        self.upper_rad = profile.safe_upper_rad.copy()
        self._tip = np.arange(1, 1 + nf)
        self._base = np.arange(1 + nf, 1 + 2 * nf)
        # residual vectors: site _vec_to minus site _vec_from (palm -> tip, then base -> tip)
        self._vec_to = np.concatenate([self._tip, self._tip])
        self._vec_from = np.concatenate([np.zeros(nf, dtype=np.int64), self._base])
        # robot hand frame at the straight-finger pose
        q0 = np.clip(np.zeros(profile.n_joints), self.lower_rad, self.upper_rad)
        p0 = self.kin.positions(q0)
        # same construction as the human's: origin -> centre of the finger bases, last finger -> index
        bases = p0[[self._base[fingers.index(f)] for f in fingers if f != "thumb"]]
        self.robot_frame = hand_frame(bases.mean(axis=0) - p0[0], bases[0] - bases[-1])
        self.robot_rest_positions = p0
        # residual weights: palm->tip then base->tip for each finger
        fw = np.array([s.thumb_weight if f == "thumb" else 1.0 for f in fingers])
        self._w = np.sqrt(np.concatenate([s.tip_weight * fw, s.base_tip_weight * fw]))
        self._tip_kp = np.array([TIP_KP[f] for f in fingers])
        self._base_kp = np.array([BASE_KP[f] for f in fingers])
        # residual vector v = w_v (p[_vec_to] - p[_vec_from]) as one matrix product with the site positions
        n_sites = 1 + 2 * nf
        self._site_diff = np.zeros((2 * nf, n_sites))
        self._site_diff[np.arange(2 * nf), self._vec_to] += self._w
        self._site_diff[np.arange(2 * nf), self._vec_from] -= self._w
        self._vectors = self.kin.combination(self._site_diff)
        self._q: np.ndarray | None = None
        self.first_iterations = int(first_iterations)
        self._init = None
        if len(profile.retarget.joint_map) == profile.n_joints:
            from b2h_robot.retarget.joint_space import JointSpaceRetargeter

            self._init = JointSpaceRetargeter(profile)
        self._last: tuple | None = None  # (q, tgt, lam, mu, prev, prior) of the last solve, for last_cost
        abd = np.array([n.endswith("_abd") and not n.startswith("thumb") for n in profile.joint_names])
        #: per-joint weights of the pull toward the joint-space answer
        self.prior_weights = s.prior_weight + s.abduction_prior_weight * abd
        # per-vector length ratios robot straight / human flat (normalize_lengths), times the global scale
        self.vector_scale = np.full(2 * nf, float(s.scale))
        kp_flat, _ = hand_fk(np.zeros((N_HAND, 3)), profile.side_index, apply_wrist=False)
        tips = kp_flat[self._tip_kp]
        h0 = np.concatenate([tips - kp_flat[_WRIST], tips - kp_flat[self._base_kp]])
        r0 = np.concatenate([p0[self._tip] - p0[0], p0[self._tip] - p0[self._base]])
        if s.normalize_lengths:
            self.vector_scale *= np.linalg.norm(r0, axis=1) / np.linalg.norm(h0, axis=1)
        # rest calibration: per-vector rotation (in the hand frame) taking the flat human direction onto the
        # straight robot direction, for the non-thumb fingers; identity otherwise
        self.rest_rotation = np.repeat(np.eye(3)[None], 2 * nf, axis=0)
        if s.rest_calibration:
            a = h0 @ human_hand_frame(kp_flat)
            b = r0 @ self.robot_frame
            for v in range(2 * nf):
                if fingers[v % nf] == "thumb":
                    continue
                ua, ub = a[v] / np.linalg.norm(a[v]), b[v] / np.linalg.norm(b[v])
                axis = np.cross(ua, ub)
                sn = np.linalg.norm(axis)
                if sn > 1e-12:
                    self.rest_rotation[v] = aa_to_matrix(axis / sn * np.arctan2(sn, ua @ ub))
        # targets() in two products: human vector v = D @ kp (tip minus wrist or base), then
        # scale_v * robot_frame @ rest_rotation_v @ (its components in the human hand frame)
        self._kp_diff = np.zeros((2 * nf, N_KEYPOINTS))
        rows = np.arange(2 * nf)
        self._kp_diff[rows, np.concatenate([self._tip_kp, self._tip_kp])] += 1.0
        self._kp_diff[rows, np.concatenate([np.full(nf, _WRIST), self._base_kp])] -= 1.0
        self._target_map = self.vector_scale[:, None, None] * (self.robot_frame @ self.rest_rotation)
        # __call__'s keypoints are hand_fk(..., apply_wrist=False)'s: the wrist and the finger bases stay at rest
        # there (so does the hand frame), and the targets are an affine map of the five fingertips (FINGERS order)
        to_frame = self._target_map @ human_hand_frame(kp_flat).T  # (V, 3, 3): target_v = to_frame_v @ vector_v
        self._tips_map = np.zeros((2 * nf * 3, len(FINGERS) * 3))
        for v in range(2 * nf):
            f = FINGERS.index(fingers[v % nf])
            self._tips_map[3 * v : 3 * v + 3, 3 * f : 3 * f + 3] = to_frame[v]
        start = kp_flat[np.concatenate([np.full(nf, _WRIST), self._base_kp])]  # where each vector starts
        self._tips_offset = -(to_frame @ start[:, :, None]).reshape(-1)
        self._eye_n = np.eye(profile.n_joints)

    # ------------------------------------------------------------------ targets
    def reset(self) -> None:
        """Drop the warm start (the next frame solves from the joint-space guess with more iterations)."""
        self._q = None

    def targets(self, kp: np.ndarray) -> np.ndarray:
        """Robot-frame target vectors ``(2 * n_fingers, 3)`` (palm->tip, then base->tip) from keypoints."""
        kp = np.asarray(kp, dtype=np.float64)
        local = (self._kp_diff @ kp) @ human_hand_frame(kp)  # rows: components in the human hand frame
        return (self._target_map @ local[:, :, None])[:, :, 0]

    def robot_vectors(self, q_rad: np.ndarray) -> np.ndarray:
        """Robot vectors ``(2 * n_fingers, 3)`` (palm->tip, base->tip) at ``q_rad``, model frame."""
        p = self.kin.positions(q_rad)
        return np.concatenate([p[self._tip] - p[0], p[self._tip] - p[self._base]])

    # ------------------------------------------------------------------ solve
    def solve(self, tgt: np.ndarray, q_init: np.ndarray, q_prev: np.ndarray | None, iterations: int,
              q_prior: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """Projected LM from ``q_init``; ``q_prev`` anchors the temporal regulariser, ``q_prior`` the prior."""
        s = self.settings
        n = q_init.size
        lam = s.smooth_weight if q_prev is not None else 0.0
        mu = self.prior_weights if q_prior is not None else np.zeros(n)
        prev = q_prev if q_prev is not None else np.zeros(n)
        prior = q_prior if q_prior is not None else np.zeros(n)
        lo, hi = self.lower_rad, self.upper_rad
        q = np.minimum(np.maximum(q_init, lo), hi)  # np.clip, bit for bit (finite bounds)
        diag = self._eye_n * (lam + mu + s.damping)
        # gradient of the regularisers lam (q - prev) + mu (q - prior) = pull * q - anchor
        pull, anchor = lam + mu, lam * prev + mu * prior
        tgt_w = tgt * self._w[:, None]  # weighted targets
        step = np.empty(n)
        chol_factor, chol_solve = self._mj.mju_cholFactor, self._mj.mju_cholSolve
        for _ in range(iterations):
            y, jac = self._vectors.evaluate(q)  # weighted robot vectors (V, 3) and jac (n, V, 3)
            Jt = jac.reshape(n, -1)  # transposed Jacobian of the residuals (y - tgt_w).reshape(-1)
            neg_g = anchor - pull * q - Jt @ (y - tgt_w).reshape(-1)
            A = Jt @ Jt.T + diag  # symmetric positive definite for damping > 0
            chol_factor(A, _MIN_PIVOT)
            chol_solve(step, A, neg_g)
            q = np.minimum(np.maximum(q + step, lo), hi)
        self._last = (q, tgt, lam, mu, prev, prior)
        return q

    @property
    def last_cost(self) -> float | None:
        """E(q) of the last solution (computed when asked: the solve itself does not need it)."""
        if self._last is None:
            return None
        q, tgt, lam, mu, prev, prior = self._last
        p = self.kin.positions(q)
        vec = np.concatenate([p[self._tip] - p[0], p[self._tip] - p[self._base]])
        r = ((vec - tgt) * self._w[:, None]).reshape(-1)
        return float(r @ r + lam * np.sum((q - prev) ** 2) + np.sum(mu * (q - prior) ** 2))

    def retarget_keypoints(self, kp: np.ndarray, hand_aa: np.ndarray | None = None) -> np.ndarray:
        """Joint angles for one hand's 21 keypoints ``(21, 3)`` (any frame, metres)."""
        kp = np.asarray(kp, dtype=np.float64)
        if kp.shape != (N_KEYPOINTS, 3):
            raise ValueError(f"keypoints: expected shape ({N_KEYPOINTS}, 3), got {kp.shape}")
        if not np.all(np.isfinite(kp)):
            raise ValueError("keypoints: non-finite value")
        q_prior = self._init(hand_aa) if (self._init is not None and hand_aa is not None) else None
        return self._solve_frame(self.targets(kp), q_prior)

    def _solve_frame(self, tgt: np.ndarray, q_prior: np.ndarray | None) -> np.ndarray:
        """Solve one frame for the targets ``tgt``, warm-started from the last frame's answer."""
        if self._q is None:
            q_init = q_prior if q_prior is not None else self.profile.rest_rad
            q = self.solve(tgt, q_init, None, self.first_iterations, q_prior)
        else:
            q = self.solve(tgt, self._q, self._q, self.settings.iterations, q_prior)
        self._q = q
        return q.copy()

    def __call__(self, hand_aa: np.ndarray) -> np.ndarray:
        """Joint angles for one canonical human hand ``(16, 3)`` of this profile's side."""
        hand_aa = check_finite(hand_aa, "hand_aa")
        if hand_aa.shape != (N_HAND, 3):
            raise ValueError(f"hand_aa: expected shape ({N_HAND}, 3), got {hand_aa.shape}")
        # one set of rotation matrices for the fingertips (the wrist left out) and the joint-space prior;
        # the same targets as self.targets(hand_fk(hand_aa, side, apply_wrist=False)[0]), to rounding
        local = finite_aa_to_matrix(hand_aa)  # aa_to_matrix without its checks: hand_aa is checked above
        tips = fingertips_from_rotations(local, self.profile.side_index)
        tgt = (self._tips_map @ tips.reshape(-1) + self._tips_offset).reshape(-1, 3)
        return self._solve_frame(tgt, self._init.from_rotations(local) if self._init is not None else None)


def fingertip_direction_error_rad(robot_palm_to_tip: np.ndarray, human_wrist_to_tip: np.ndarray,
                                  robot_frame: np.ndarray, human_frame: np.ndarray) -> np.ndarray:  # fmt: skip
    """Angle (rad) between robot palm->tip and human wrist->tip directions, each in its own hand frame.

    ``robot_palm_to_tip`` / ``human_wrist_to_tip``: ``(..., F, 3)``; frames ``(..., 3, 3)`` (columns long,
    across, normal) as built by :func:`hand_frame`.
    """
    a = robot_palm_to_tip @ robot_frame
    b = human_wrist_to_tip @ human_frame
    cos = np.sum(a * b, -1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.arccos(np.clip(cos, -1.0, 1.0))
