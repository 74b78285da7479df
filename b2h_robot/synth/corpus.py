"""Write a whole corpus: ``DIR/speaker_XX/clip_YYY.npz`` plus ``DIR/corpus.json``."""

from __future__ import annotations

import json
import re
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
    MAX_MINUTES,
    PHASES,
    check_minutes,
    clip_lengths_s,
    generate_clip,
)
from b2h_robot.synth.idle import IdlePool
from b2h_robot.synth.styles import SHAPE_STRENGTH_RANGE, SpeakerStyle, sample_styles

#: The most speakers in a corpus (the shipped model's has 12, the largest tried 48; ``sample_styles`` of 10^8 never
#: ends), and the most minutes in a whole corpus, all speakers together (1 667 h).
MAX_SPEAKERS = 1000
MAX_TOTAL_MINUTES = MAX_MINUTES


def check_corpus_size(n_speakers: int, minutes: float, speakers_what: str = "n_speakers",
                      minutes_what: str = "minutes") -> None:  # fmt: skip
    """Refuse a corpus that no use needs and that would not finish: over :data:`MAX_SPEAKERS` speakers, or over
    :data:`MAX_TOTAL_MINUTES` in all (``minutes`` is checked by :func:`check_minutes`); the options are named by
    ``speakers_what`` and ``minutes_what``."""
    if n_speakers < 1:
        raise ValueError(f"{speakers_what}: expected at least 1, got {n_speakers}")
    if n_speakers > MAX_SPEAKERS:
        raise ValueError(f"{speakers_what}: expected at most {MAX_SPEAKERS} speakers, got {n_speakers}")
    check_minutes(minutes, minutes_what)
    total = n_speakers * minutes
    if total > MAX_TOTAL_MINUTES:
        raise ValueError(f"{speakers_what} {n_speakers} x {minutes_what} {minutes:g} = {total:g} minutes: expected at "
                         f"most {MAX_TOTAL_MINUTES:.0f} minutes ({MAX_TOTAL_MINUTES / 60:.0f} h) in the whole corpus")


#: The corpus summary beside the speaker folders.
CORPUS_FILE = "corpus.json"
_SPEAKER_FOLDER = re.compile(r"speaker_\d+")
_CLIP_FILE = re.compile(r"clip_\d+\.npz(\.tmp\.npz)?")  # a clip, or the temporary file of one being written


def _is_synth_summary(path: Path) -> bool:
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(summary, dict) and summary.get("generator") == "b2h_robot.synth"


def _plain(path: Path, folder: bool) -> bool:
    return not path.is_symlink() and (path.is_dir() if folder else path.is_file())


def corpus_folder_problem(out: str | Path, what: str = "--out") -> str | None:
    """Why the folder ``out`` cannot take a corpus (checked before anything is generated), or None.

    Taken: a folder that does not exist, an empty folder, and a previous corpus (what :func:`write_corpus` writes:
    its ``corpus.json`` and ``speaker_XX/clip_YYY.npz`` folders, also without ``corpus.json``: a run that was
    stopped), which :func:`remove_previous_corpus` removes before the new one is written.  Refused, naming
    ``what``: a folder that holds anything else (its files would sit among the clips, and be read as part of the
    corpus)."""
    out = Path(out)
    if not out.is_dir():
        return None  # a new folder (common.paths.output_folder refuses a file)
    try:
        others = []
        for entry in sorted(out.iterdir()):
            if entry.name == CORPUS_FILE and _plain(entry, folder=False):
                if not _is_synth_summary(entry):
                    others.append(f"{entry.name}, not a synth corpus's")
            elif _SPEAKER_FOLDER.fullmatch(entry.name) and _plain(entry, folder=True):
                others += [f"{entry.name}/{q.name}" for q in sorted(entry.iterdir())
                           if not (_CLIP_FILE.fullmatch(q.name) and _plain(q, folder=False))]
            else:
                others.append(entry.name)
    except OSError as e:
        return f"{what} {out}: cannot list the folder ({e.strerror or e})"
    if not others:
        return None
    shown = ", ".join(others[:5]) + (f" and {len(others) - 5} more" if len(others) > 5 else "")
    return (f"{what} {out}: the folder holds files that are not a synth corpus ({shown}); give a new or empty "
            f"folder, or a previous synth --out (its corpus is replaced)")


def remove_previous_corpus(out: str | Path) -> int:
    """Remove the previous corpus in ``out`` (a folder :func:`corpus_folder_problem` took): ``corpus.json``
    first, then the clips (and temporary files) of its ``speaker_XX`` folders and those folders; nothing else.
    Returns the number of clip files removed."""
    out = Path(out)
    if not out.is_dir():
        return 0
    (out / CORPUS_FILE).unlink(missing_ok=True)
    removed = 0
    for folder in sorted(out.iterdir()):
        if not (_SPEAKER_FOLDER.fullmatch(folder.name) and _plain(folder, folder=True)):
            continue
        for clip in folder.iterdir():
            if _CLIP_FILE.fullmatch(clip.name) and _plain(clip, folder=False):
                clip.unlink()
                removed += 1
        try:
            folder.rmdir()
        except OSError:
            pass  # something else there (corpus_folder_problem refused such a folder): it stays
    return removed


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
    check_corpus_size(n_speakers, minutes)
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
    (out / CORPUS_FILE).write_text(json.dumps(summary, indent=2))
    return summary
