"""QA findings in ``convert`` and ``synth``: outputs that would replace an input, empty input paths, an upper-case
``.NPZ`` suffix; synth into a folder that holds other files or an older corpus, bounds on its sizes, and no
temporary file left when it is stopped."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from b2h_robot.cli.main import main
from b2h_robot.formats.bvh import write_bvh
from b2h_robot.formats.clip import Clip, load_clip, save_clip


def _clip(path: Path, frames: int = 90) -> Path:
    t = np.arange(frames) / 30.0
    arms = np.zeros((frames, 6, 3))
    arms[:, 2, 2] = -1.0 + 0.3 * np.sin(t)
    return save_clip(Clip(fps=30.0, arms=arms, hands=np.zeros((frames, 2, 16, 3))), path)


def _bvh(path: Path) -> Path:
    from dataset_trees import bvh_source

    write_bvh(path, bvh_source("zeggs", frames=60))
    return path


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# --- convert: an output that is one of the inputs -------------------------------------------------------------


def test_convert_refuses_an_output_that_is_one_of_its_inputs(tmp_path, capsys):
    cvb = tmp_path / "cvb"
    cvb.mkdir()
    _bvh(cvb / "take.bvh")
    _clip(cvb / "take.npz", frames=360)
    before = _tree(cvb)
    assert main(["convert", str(cvb / "take.bvh"), str(cvb / "take.npz"), "--out", str(cvb)]) == 2
    err = capsys.readouterr().err
    assert f"--out: {cvb / 'take.npz'} is an input ({cvb / 'take.npz'})" in err and "Traceback" not in err
    assert _tree(cvb) == before  # nothing converted, the user's clip untouched
    assert load_clip(cvb / "take.npz").n_frames == 360
    # a folder converted into itself: the same
    assert main(["convert", str(cvb), "--out", str(cvb)]) == 2
    assert "is an input" in capsys.readouterr().err and _tree(cvb) == before
    # a single input converted onto itself, by another spelling
    assert main(["convert", str(cvb / "take.npz"), "--out", str(cvb / "." / "take.npz")]) == 2
    assert "is an input" in capsys.readouterr().err and _tree(cvb) == before


def test_convert_refuses_a_duplicate_stem_output_that_is_an_input(tmp_path, capsys):
    """The planned names (a second ``take`` becomes ``take_2``) are checked too, before anything is written."""
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    _clip(a / "take.npz")
    _clip(b / "take.npz")
    out = tmp_path / "out"
    out.mkdir()
    _clip(out / "take_2.npz", frames=120)
    before = _tree(out)
    assert main(["convert", str(a / "take.npz"), str(b / "take.npz"), str(out / "take_2.npz"), "--out",
                 str(out)]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert f"{out / 'take_2.npz'} is an input" in err
    assert _tree(out) == before
    # without the clash: take, take_2 as before
    assert main(["convert", str(a / "take.npz"), str(b / "take.npz"), "--out", str(tmp_path / "o2"), "--quiet"]) == 0
    assert sorted(p.name for p in (tmp_path / "o2").iterdir()) == ["take.npz", "take_2.npz"]


def test_convert_refusing_leaves_no_output_folder(tmp_path, capsys):
    src = tmp_path / "src"
    src.mkdir()
    _clip(src / "a.npz")
    _clip(src / "b.npz")
    assert main(["convert", str(src), "--out", str(src)]) == 2
    capsys.readouterr()
    assert sorted(p.name for p in src.iterdir()) == ["a.npz", "b.npz"]


# --- convert: empty input paths ----------------------------------------------------------------------------------


@pytest.mark.parametrize("blank", ["", "  "])
def test_convert_refuses_an_empty_input_path(tmp_path, capsys, monkeypatch, blank):
    monkeypatch.chdir(tmp_path)
    _clip(tmp_path / "here.npz")
    assert main(["convert", blank, "--out", "x.npz"]) == 2
    err = capsys.readouterr().err
    assert f"IN {blank!r}: an empty path names no motion file or folder" in err
    assert main(["convert", str(tmp_path / "here.npz"), blank, "--out", "outdir"]) == 2
    assert f"IN {blank!r}" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["here.npz"]


def test_convert_refuses_a_missing_input_before_converting_anything(tmp_path, capsys, monkeypatch):
    """QA: ``convert nofile.bvh --out x.npz`` exited 1 (a conversion failure) without the hint every other command's
    wrong path gets; in a batch the files before it were converted.  Now exit 2, one line, nothing written."""
    monkeypatch.chdir(tmp_path)
    _clip(tmp_path / "here.npz")
    assert main(["convert", "nofile.bvh", "--out", "x.npz"]) == 2
    err = capsys.readouterr().err
    assert f"IN nofile.bvh: no such file or folder (relative to {tmp_path})" in err and "B2H_TRACEBACK" in err
    assert main(["convert", "here.npz", "gone.bvh", "gone2.npz", "--out", "outdir/"]) == 2
    assert "IN gone.bvh: no such file or folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["here.npz"]


# --- convert: an upper-case suffix ---------------------------------------------------------------------------------


def test_convert_keeps_an_upper_case_npz_suffix(tmp_path, capsys):
    src = _clip(tmp_path / "in.npz")
    assert main(["convert", str(src), "--out", str(tmp_path / "ZUP.NPZ")]) == 0
    assert f"-> {tmp_path / 'ZUP.NPZ'} (" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ZUP.NPZ", "in.npz"]
    assert load_clip(tmp_path / "ZUP.NPZ").n_frames == 90
    assert main(["convert", str(src), "--out", str(tmp_path / "plain")]) == 0  # no suffix: .npz added, as before
    assert (tmp_path / "plain.npz").is_file()


def test_save_clip_keeps_any_case_of_npz(tmp_path):
    assert _clip(tmp_path / "A.Npz") == tmp_path / "A.Npz"
    assert _clip(tmp_path / "b") == tmp_path / "b.npz"
    assert _clip(tmp_path / "c.v2") == tmp_path / "c.v2.npz"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["A.Npz", "b.npz", "c.v2.npz"]


# --- synth: the output folder ------------------------------------------------------------------------------------


def _synth(out: Path, *extra: str) -> list[str]:
    return ["synth", "--minutes", "0.05", "--out", str(out), "--quiet", *extra]


def test_synth_replaces_a_previous_corpus_and_leaves_none_of_its_clips(tmp_path, capsys):
    import json

    out = tmp_path / "c2"
    assert main(_synth(out, "--speakers", "2")) == 0
    assert sorted(p.name for p in out.iterdir()) == ["corpus.json", "speaker_00", "speaker_01"]
    (out / "speaker_01" / "clip_066.npz.tmp.npz").write_bytes(b"left by a run that was killed")
    capsys.readouterr()
    assert main(_synth(out, "--speakers", "1", "--seed", "5")) == 0
    assert f"synth: {out}: the previous corpus there is replaced" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["corpus.json", "speaker_00"]
    summary = json.loads((out / "corpus.json").read_text())
    assert summary["n_speakers"] == 1 and summary["seed"] == 5
    listed = {c["path"] for s in summary["speakers"].values() for c in s["clips"]}
    assert {p.relative_to(out).as_posix() for p in out.rglob("*.npz")} == listed
    # a corpus whose run was stopped (clips, no corpus.json) is replaced too
    (out / "corpus.json").unlink()
    (out / "speaker_03").mkdir()
    (out / "speaker_03" / "clip_000.npz").write_bytes(b"x")
    assert main(_synth(out, "--speakers", "1")) == 0
    assert sorted(p.name for p in out.iterdir()) == ["corpus.json", "speaker_00"]


@pytest.mark.parametrize(
    ("make", "shown"),
    [
        (lambda d: (d / "notes.txt").write_text("mine"), "notes.txt"),
        (lambda d: (d / "corpus.json").write_text('{"tool": "other"}'), "corpus.json, not a synth corpus's"),
        (lambda d: (d / "speaker_00").mkdir() or (d / "speaker_00" / "mine.wav").write_bytes(b"x"),
         "speaker_00/mine.wav"),
        (lambda d: (d / "sub").mkdir(), "sub"),
    ],
)
def test_synth_refuses_a_folder_holding_other_files(tmp_path, capsys, make, shown):
    out = tmp_path / "notes"
    out.mkdir()
    make(out)
    before = _tree(out)
    dirs = sorted(p.relative_to(out) for p in out.rglob("*"))
    assert main(_synth(out, "--speakers", "1")) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"b2h-robot synth: --out {out}: the folder holds files that are not a synth corpus "
                          f"({shown}); give a new or empty folder") and "Traceback" not in err, err
    assert _tree(out) == before and sorted(p.relative_to(out) for p in out.rglob("*")) == dirs


def test_synth_into_a_previous_corpus_with_a_foreign_file_touches_nothing(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(_synth(out, "--speakers", "1")) == 0
    (out / "notes.txt").write_text("mine")
    before = _tree(out)
    assert main(_synth(out, "--speakers", "2")) == 2
    assert "(notes.txt)" in capsys.readouterr().err
    assert _tree(out) == before


def test_synth_into_an_empty_folder_still_works(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert main(_synth(out, "--speakers", "1")) == 0
    assert (out / "corpus.json").is_file()


# --- synth: sizes that never finish, a run that is stopped ---------------------------------------------------


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--minutes", "1e308"], "--minutes: expected at most 100000 (1667 h), got 1e+308"),
        (["--minutes", "1e6"], "--minutes: expected at most 100000 (1667 h), got 1000000.0"),
        (["--speakers", "100000000"], "--speakers: expected at most 1000 speakers, got 100000000"),
        (["--speakers", "1001", "--minutes", "0.05"], "--speakers: expected at most 1000 speakers, got 1001"),
        (["--speakers", "8", "--minutes", "20000"],
         "--speakers 8 x --minutes 20000 = 160000 minutes: expected at most 100000 minutes (1667 h) in the whole "
         "corpus"),
    ],
)
def test_synth_refuses_a_corpus_that_would_never_finish(tmp_path, capsys, extra, words):
    out = tmp_path / "big"
    assert main(["synth", "--out", str(out), "--quiet", *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"b2h-robot synth: {words}\n") and "Traceback" not in err, err
    assert not out.exists()


def test_the_largest_sizes_are_taken_by_the_library_checks():
    from b2h_robot.synth.corpus import MAX_SPEAKERS, MAX_TOTAL_MINUTES, check_corpus_size
    from b2h_robot.synth.generator import MAX_MINUTES, check_minutes

    check_corpus_size(MAX_SPEAKERS, MAX_TOTAL_MINUTES / MAX_SPEAKERS)
    check_corpus_size(1, MAX_TOTAL_MINUTES)
    check_minutes(MAX_MINUTES)
    with pytest.raises(ValueError, match="minutes: expected at most 100000"):
        check_minutes(MAX_MINUTES * 1.01)


_STOPPED = """
import os, signal, sys
import numpy as np
save = np.savez_compressed
def save_then_stopped(path, **arrays):  # the clip's temporary file is written when the signal comes
    save(path, **arrays)
    os.kill(os.getpid(), signal.{sig})
    import time
    time.sleep(5)
np.savez_compressed = save_then_stopped
from b2h_robot.cli.main import main
sys.exit(main(["synth", "--speakers", "1", "--minutes", "0.05", "--quiet", "--out", sys.argv[1]]))
"""


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_stopped_synth_leaves_no_temporary_file(tmp_path, sig):
    import os
    import subprocess
    import sys

    out = tmp_path / "c"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    done = subprocess.run([sys.executable, "-c", _STOPPED.format(sig=sig), str(out)], capture_output=True, text=True,
                          timeout=120, env=env)  # fmt: skip
    assert done.returncode == 130, (done.returncode, done.stderr)
    assert "interrupted" in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert not list(tmp_path.rglob("*.tmp.npz"))
    assert not out.exists()  # the folders it made, left empty, are gone


def test_convert_refuses_a_joint_map_that_no_input_uses(tmp_path, capsys):
    """--joint-map maps BVH joints: given with .npz inputs only it was ignored without a word."""
    src = save_clip(Clip(fps=30.0, arms=np.zeros((10, 6, 3))), tmp_path / "a.npz")
    assert main(["convert", str(src), "--joint-map", "zeggs", "--out", str(tmp_path / "o.npz")]) == 2
    assert "--joint-map zeggs: maps BVH joints, and none of the 1 input(s) is a .bvh file" in capsys.readouterr().err
    assert not (tmp_path / "o.npz").exists()
