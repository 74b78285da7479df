"""Speaker styles of the procedural gesture corpus: one dataclass, one sampler."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from b2h_robot.synth.poses import BEAT_SHAPES, HAND_SHAPES, ICONIC_SHAPES

HANDEDNESS: tuple[str, ...] = ("right", "left", "both")
#: Rest poses: arms hanging, hands clasped low in front, hands on the belly, one hand on the hip (the
#: other hanging), arms crossed over the chest.  A speaker has a habitual one (``rest_pose``) and
#: moves to others between gesture units (``rest_alternatives``, ``rest_switch_prob``).
REST_POSES: tuple[str, ...] = ("hanging", "clasped", "belly", "hip", "crossed")
GESTURE_KINDS: tuple[str, ...] = ("beat", "deictic", "iconic", "metaphoric", "adaptor")


@dataclass(frozen=True)
class SpeakerStyle:
    """How one synthetic speaker gestures.  Angles in degrees, times in seconds or frames (30 fps)."""

    speaker_id: int
    tempo: float = 1.0  # > 1: faster strokes and shorter phases
    amplitude: float = 1.0  # scales stroke excursions
    handedness: str = "right"  # dominant hand: "left", "right" or "both"
    rest_pose: str = "hanging"  # "hanging", "clasped" (hands clasped in front) or "belly" (hands on belly)
    beat_shape: str = "relaxed"  # habitual hand shape of beats
    iconic_shapes: tuple[str, ...] = ("cup", "flat")  # preferred iconic hand shapes
    kind_weights: tuple[float, ...] = (0.4, 0.15, 0.15, 0.2, 0.1)  # GESTURE_KINDS order
    finger_tension_deg: float = 0.0  # added to every finger flexion (tense speakers curl more)
    spread_scale: float = 1.0  # scales finger spreads of open shapes
    rest_mean_s: float = 2.0  # mean rest between gesture units
    unit_mean_gestures: float = 3.0  # mean gestures per unit
    hold_scale: float = 1.0  # scales post-stroke holds
    bilateral_prob: float = 0.4  # chance that a one-or-two-handed gesture uses both arms
    gesture_height_deg: float = 0.0  # added elbow flexion in gesture space (higher hands)
    gesture_width_deg: float = 0.0  # added plane-of-elevation angle (hands wider apart when < 0)
    jitter_deg: float = 0.8  # smooth arm noise
    finger_noise_deg: float = 2.0  # smooth finger noise
    hand_lag_frames: int = 0  # hand-shape keys relative to arm keys: < 0 leads, > 0 lags
    flick_lag_frames: int = 1  # beat finger flick relative to the forearm speed peak
    flick_deg: float = 18.0  # beat finger-flick extension at MCP
    wrist_follow: float = 0.04  # wrist follow-through: degrees of wrist per deg/s of elbow speed
    rest_alternatives: tuple[str, ...] = ()  # other rest poses this speaker takes between units
    rest_switch_prob: float = 0.3  # chance that a rest uses one of the alternatives
    hip_side: int = 1  # the arm ("hip" rest) that rests on the hip: 0 left, 1 right
    collar_rest_deg: float = -19.5  # collar raise at rest (< 0: the shoulder girdle hangs lower than the T-pose)
    collar_fwd_rest_deg: float = 5.0  # collar protraction at rest
    collar_gain: float = 0.2  # collar raise per degree of upper-arm elevation above the rest (scapular rhythm)
    shrug_prob: float = 0.15  # chance that a presenting / weighing gesture comes with a shrug
    sway_deg: float = 2.0  # slow postural sway of the arms (about 0.1-0.5 Hz)
    tempo_var: float = 0.15  # spread (log) of the tempo from one gesture unit to the next
    shape_strength: float = 0.6  # how far gesture hand shapes go from the relaxed hand (0 = never leave it)
    hand_smooth_s: float = 0.12  # hand-shape changes are slowed by a Gaussian low-pass of this width
    sympathy: float = 0.15  # share of a gesturing arm's quick movement echoed by the resting arm
    lax_share: float = 0.0  # chance that a gesture's hand shape is the lax flat hand instead (0: never)

    def __post_init__(self) -> None:
        if self.handedness not in HANDEDNESS:
            raise ValueError(f"SpeakerStyle.handedness: expected one of {HANDEDNESS}, got {self.handedness!r}")
        for r in (self.rest_pose, *self.rest_alternatives):
            if r not in REST_POSES:
                raise ValueError(f"SpeakerStyle.rest_pose: expected one of {REST_POSES}, got {r!r}")
        if self.hip_side not in (0, 1):
            raise ValueError(f"SpeakerStyle.hip_side: expected 0 (left) or 1 (right), got {self.hip_side!r}")
        for name in ("rest_switch_prob", "shrug_prob", "shape_strength", "lax_share"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0.0 <= v <= 1.0):
                raise ValueError(f"SpeakerStyle.{name}: expected a number in [0, 1], got {v!r}")
        for name in (self.beat_shape, *self.iconic_shapes):
            if name not in HAND_SHAPES:
                raise ValueError(f"SpeakerStyle: unknown hand shape {name!r}; expected one of {tuple(HAND_SHAPES)}")
        if len(self.kind_weights) != len(GESTURE_KINDS) or min(self.kind_weights) < 0 or sum(self.kind_weights) <= 0:
            raise ValueError(
                f"SpeakerStyle.kind_weights: expected {len(GESTURE_KINDS)} non-negative weights "
                f"({', '.join(GESTURE_KINDS)}), got {self.kind_weights!r}"
            )
        for name in ("tempo", "amplitude", "rest_mean_s", "unit_mean_gestures", "hold_scale"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"SpeakerStyle.{name}: expected a positive number, got {v!r}")

    @property
    def name(self) -> str:
        return f"speaker_{self.speaker_id:02d}"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["iconic_shapes"] = list(self.iconic_shapes)
        d["rest_alternatives"] = list(self.rest_alternatives)
        d["kind_weights"] = [round(float(w), 4) for w in self.kind_weights]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SpeakerStyle:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"SpeakerStyle: unknown fields {sorted(unknown)}")
        d = dict(d)
        if "iconic_shapes" in d:
            d["iconic_shapes"] = tuple(d["iconic_shapes"])
        if "rest_alternatives" in d:
            d["rest_alternatives"] = tuple(d["rest_alternatives"])
        if "kind_weights" in d:
            d["kind_weights"] = tuple(float(w) for w in d["kind_weights"])
        return cls(**d)


#: the default range of the speakers' ``shape_strength`` (how far gesture shapes leave the relaxed hand)
SHAPE_STRENGTH_RANGE = (0.35, 0.65)


def sample_styles(n: int, seed: int, *, shape_strength: tuple[float, float] = SHAPE_STRENGTH_RANGE,
                  lax_share: float = 0.0) -> list[SpeakerStyle]:  # fmt: skip
    """``n`` varied speaker styles, deterministic under ``seed``.

    ``shape_strength = (lo, hi)``: the range the speakers' ``shape_strength`` is drawn from (uniform; the
    default 0.35-0.65). A wider range down to 0 randomises how closely the hands follow the gestures
    (speakers whose hands hardly leave the relaxed hand); the same seed draws every other field alike.
    ``lax_share``: every speaker's ``lax_share`` (not drawn: the other fields are the same for any value),
    the chance that a gesture made at the speaker's shape strength takes the lax flat hand instead of
    its own shape (docs/corpus.md, "Hands").

    Handedness and rest pose are dealt round-robin from shuffled orders so that a handful of speakers
    already covers every handedness and every rest pose; the continuous parameters are drawn.

    The collar at rest (``collar_rest_deg``, ``collar_fwd_rest_deg``) is drawn from the 5-95 %
    range measured on ReActIdle's standing-idle recordings (collar raise -21.8 to -16.0 deg,
    protraction 4.3 to 5.2 deg, widened); the collar's share of arm elevation (``collar_gain``,
    0.15-0.3 deg per deg) follows the scapulohumeral rhythm (Inman et al. 1944: about 1 deg of
    scapula per 2 deg of glenohumeral motion; the clavicle elevates less than the scapula rotates,
    Ludewig et al. 2009).
    """
    if n < 1:
        raise ValueError(f"n: expected at least 1 speaker, got {n}")
    lo, hi = (float(v) for v in shape_strength)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo <= hi <= 1.0):
        raise ValueError(f"shape_strength: expected a range 0 <= lo <= hi <= 1, got {shape_strength!r}")
    if not (np.isfinite(lax_share) and 0.0 <= lax_share <= 1.0):
        raise ValueError(f"lax_share: expected a number in [0, 1], got {lax_share!r}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5EED]))
    hands = list(rng.permutation(HANDEDNESS))
    rests = list(rng.permutation(REST_POSES))
    out = []
    for i in range(n):
        weights = rng.dirichlet([3.5, 2.0, 2.0, 2.0, 1.0])
        out.append(
            SpeakerStyle(
                speaker_id=i,
                tempo=float(np.round(rng.uniform(0.8, 1.5), 3)),
                amplitude=float(np.round(rng.uniform(0.7, 1.3), 3)),
                handedness=str(hands[i % 3]),
                rest_pose=str(rests[i % len(REST_POSES)]),
                beat_shape=str(rng.choice(BEAT_SHAPES)),
                iconic_shapes=tuple(str(s) for s in rng.choice(ICONIC_SHAPES, size=2, replace=False)),
                kind_weights=tuple(float(np.round(w, 4)) for w in weights),
                finger_tension_deg=float(np.round(rng.uniform(-8.0, 8.0), 2)),
                spread_scale=float(np.round(rng.uniform(0.6, 1.3), 3)),
                rest_mean_s=float(np.round(np.exp(rng.uniform(np.log(0.3), np.log(3.0))), 2)),
                unit_mean_gestures=float(np.round(rng.uniform(2.0, 5.5), 2)),
                hold_scale=float(np.round(rng.uniform(0.3, 1.4), 3)),
                bilateral_prob=float(np.round(rng.uniform(0.2, 0.7), 3)),
                gesture_height_deg=float(np.round(rng.uniform(-10.0, 12.0), 2)),
                gesture_width_deg=float(np.round(rng.uniform(-12.0, 10.0), 2)),
                jitter_deg=float(np.round(rng.uniform(0.3, 1.2), 3)),
                finger_noise_deg=float(np.round(rng.uniform(1.0, 4.0), 3)),
                hand_lag_frames=int(rng.integers(-4, 5)),
                flick_lag_frames=int(rng.integers(-1, 4)),
                flick_deg=float(np.round(rng.uniform(6.0, 14.0), 2)),
                wrist_follow=float(np.round(rng.uniform(0.02, 0.07), 4)),
                rest_alternatives=tuple(
                    str(r) for r in rng.choice([r for r in REST_POSES if r != rests[i % len(REST_POSES)]],
                                               size=int(rng.integers(1, 4)), replace=False)
                ),
                rest_switch_prob=float(np.round(rng.uniform(0.15, 0.5), 3)),
                hip_side=int(rng.integers(0, 2)),
                collar_rest_deg=float(np.round(rng.uniform(-23.0, -15.0), 2)),
                collar_fwd_rest_deg=float(np.round(rng.uniform(2.0, 8.0), 2)),
                collar_gain=float(np.round(rng.uniform(0.15, 0.3), 3)),
                shrug_prob=float(np.round(rng.uniform(0.05, 0.3), 3)),
                sway_deg=float(np.round(rng.uniform(0.6, 2.0), 3)),
                tempo_var=float(np.round(rng.uniform(0.08, 0.22), 3)),
                shape_strength=float(np.round(rng.uniform(lo, hi), 3)),
                hand_smooth_s=float(np.round(rng.uniform(0.08, 0.16), 3)),
                sympathy=float(np.round(rng.uniform(0.08, 0.2), 3)),
                lax_share=float(lax_share),
            )
        )
    return out
