"""Write a whole corpus: ``DIR/speaker_XX/clip_YYY.npz`` plus ``DIR/corpus.json``."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.formats.clip import save_clip
from b2h_robot.progress import progress
from b2h_robot.synth.generator import (
    FPS,
    GENERATOR_VERSION,
    KIND_LABELS,
    LICENCE_NOTE,
    PHASES,
    check_minutes,
    clip_lengths_s,
    generate_clip,
)
from b2h_robot.synth.idle import IdlePool
from b2h_robot.synth.styles import SHAPE_STRENGTH_RANGE, SpeakerStyle, sample_styles


def write_corpus(
    out_dir: str | Path,
    n_speakers: int,
    minutes: float,
    seed: int,
    *,
    styles: Sequence[SpeakerStyle] | None = None,
    show_progress: bool = True,
    idle_pool: IdlePool | None = None,
    shape_strength: tuple[float, float] = SHAPE_STRENGTH_RANGE,
    lax_share: float = 0.0,
) -> dict[str, Any]:
    """Generate ``minutes`` per speaker for ``n_speakers`` speakers into ``out_dir``; returns the summary.

    The summary (also written as ``corpus.json``) lists every speaker's style and clips and the
    generation time.  ``idle_pool``: recorded idle arms spliced into some rests (see
    :func:`b2h_robot.synth.generator.splice_idle`); without it nothing external is read.
    ``shape_strength``: the range of the speakers' gesture shape strength, ``lax_share`` their chance of the lax
    flat hand (:func:`sample_styles`; both ignored with ``styles``).
    """
    if n_speakers < 1:
        raise ValueError(f"n_speakers: expected at least 1, got {n_speakers}")
    check_minutes(minutes)
    if int(seed) < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    styles_given = styles is not None
    styles = list(styles) if styles_given else sample_styles(
        n_speakers, seed, shape_strength=shape_strength, lax_share=lax_share
    )
    if len(styles) != n_speakers:
        raise ValueError(f"styles: expected {n_speakers} styles, got {len(styles)}")
    jobs = []
    for style in styles:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(style.speaker_id), 0xC11B]))
        for i, secs in enumerate(clip_lengths_s(minutes * 60.0, rng)):
            jobs.append((style, i, secs))
    t0 = time.perf_counter()
    speakers: dict[str, dict[str, Any]] = {
        s.name: {"speaker_id": s.speaker_id, "style": s.to_dict(), "clips": [], "n_frames": 0} for s in styles
    }
    phase_frames = np.zeros(len(PHASES), dtype=np.int64)
    kind_frames = np.zeros(len(KIND_LABELS), dtype=np.int64)
    for style, i, secs in progress(jobs, total=len(jobs), desc="synth", disable=not show_progress):
        clip = generate_clip(style, secs, seed, clip_index=i, idle_pool=idle_pool)
        rel = Path(style.name) / f"clip_{i:03d}.npz"
        save_clip(clip, out / rel)
        entry = speakers[style.name]
        n_gestures = clip.meta["n_gestures"]
        entry["clips"].append({"path": rel.as_posix(), "n_frames": clip.n_frames, "n_gestures": n_gestures})
        entry["n_frames"] += clip.n_frames
        phase_frames += np.bincount(clip.extra["phase"], minlength=len(PHASES))
        kind_frames += np.bincount(clip.extra["gesture_kind"], minlength=len(KIND_LABELS))
    elapsed = time.perf_counter() - t0
    total_frames = int(sum(s["n_frames"] for s in speakers.values()))
    summary = {
        "generator": "b2h_robot.synth",
        "generator_version": GENERATOR_VERSION,
        "licence": LICENCE_NOTE if idle_pool is None else idle_pool.licence_note(),
        "fps": FPS,
        "seed": int(seed),
        "n_speakers": n_speakers,
        "minutes_per_speaker": float(minutes),
        "n_clips": len(jobs),
        "total_frames": total_frames,
        "total_hours": round(total_frames / FPS / 3600.0, 4),
        "generation_s": round(elapsed, 2),
        "phase_fraction": {
            p: round(float(n) / max(total_frames, 1), 4) for p, n in zip(PHASES, phase_frames, strict=True)
        },
        "gesture_kind_fraction": {
            k: round(float(n) / max(total_frames, 1), 4) for k, n in zip(KIND_LABELS, kind_frames, strict=True)
        },
        "idle_arms": None if idle_pool is None else idle_pool.describe(),
        "shape_strength_range": None if styles_given else [float(v) for v in shape_strength],
        "lax_share": None if styles_given else float(lax_share),
        "speakers": speakers,
    }
    (out / "corpus.json").write_text(json.dumps(summary, indent=2))
    return summary
