"""``synth`` (and ``demo``) on inputs that cannot work: one line naming the option and the value, exit 2, no
traceback, and no output folder left behind; the shortest length the generator makes is accepted."""

from __future__ import annotations

import pytest

from b2h_robot.cli.main import main
from b2h_robot.synth import generate_clip, generate_speaker_clips, sample_styles, write_corpus
from b2h_robot.synth.generator import FPS, MIN_CLIP_FRAMES, MIN_MINUTES


def _err(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return err


def _synth(out, *extra: str) -> list[str]:
    return ["synth", "--speakers", "1", "--minutes", "0.05", "--out", str(out), "--quiet", *extra]


def test_too_short_minutes_is_refused_naming_the_minimum(tmp_path, capsys):
    out = tmp_path / "new" / "corpus"
    for minutes in ("0.001", "0.0001"):  # 2 frames (broke the rendering), 0 frames (gave an empty corpus)
        argv = _synth(out)
        argv[argv.index("--minutes") + 1] = minutes
        assert main(argv) == 2
        err = _err(capsys)
        assert err.startswith("b2h-robot synth: --minutes: expected at least 0.00167 (0.1 s, 3 frames at 30 fps")
        assert f"got {minutes}" in err and "broadcast" not in err
    assert not (tmp_path / "new").exists()


def test_the_minimum_length_works(tmp_path):
    assert MIN_CLIP_FRAMES == 3 and MIN_MINUTES == pytest.approx(MIN_CLIP_FRAMES / FPS / 60)
    summary = write_corpus(tmp_path / "c", n_speakers=2, minutes=MIN_MINUTES, seed=5, show_progress=False)
    assert summary["n_clips"] == 2 and summary["total_frames"] == 2 * MIN_CLIP_FRAMES
    for style in sample_styles(8, seed=1):  # the generator's shortest clip, any style
        assert generate_clip(style, MIN_CLIP_FRAMES / FPS, seed=3).n_frames == MIN_CLIP_FRAMES
    with pytest.raises(ValueError, match=r"seconds: expected at least 0.1 s \(3 frames at 30 fps\), got 0.06"):
        generate_clip(sample_styles(1, seed=0)[0], 0.06, seed=0)
    with pytest.raises(ValueError, match=r"minutes: expected at least 0.00167"):
        generate_speaker_clips(sample_styles(1, seed=0)[0], minutes=0.001, seed=0)
    with pytest.raises(ValueError, match=r"seed: expected a non-negative integer, got -1"):
        write_corpus(tmp_path / "never", n_speakers=1, minutes=1.0, seed=-1, show_progress=False)
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--seed", "-1"], "argument --seed: expected a non-negative integer, got -1"),
        (["--seed", "x"], "argument --seed: expected a non-negative integer, got 'x'"),
        (["--idle-share", "2"], "argument --idle-share: expected a number in [0, 1], got '2'"),  # without --idle-arms
        (["--idle-share", "-0.1"], "argument --idle-share: expected a number in [0, 1], got '-0.1'"),
    ],
)
def test_bad_options_name_the_option(tmp_path, capsys, extra, words):
    with pytest.raises(SystemExit) as e:
        main(_synth(tmp_path / "c", *extra))
    assert e.value.code == 2
    err = _err(capsys)
    assert words in err and "IdlePool" not in err, err
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("cmd", ["synth", "demo"])
def test_out_that_is_a_file_is_refused(tmp_path, capsys, cmd):
    good = tmp_path / "good.npz"
    good.write_bytes(b"a file")
    inside = f"--out {good / 'sub'}: is inside {good}, a file, expected a folder"
    for out, words in [(good, f"--out {good}: is a file, expected a folder"), (good / "sub", inside)]:
        argv = _synth(out) if cmd == "synth" else ["demo", "--out", str(out), "--seconds", "1", "--no-sim"]
        assert main(argv) == 2
        err = _err(capsys)
        assert err.startswith(f"b2h-robot {cmd}: {words}") and "Errno" not in err, err
    assert good.read_bytes() == b"a file" and sorted(p.name for p in tmp_path.iterdir()) == ["good.npz"]


def test_a_failed_run_removes_the_folders_it_made(tmp_path, monkeypatch, capsys):
    import b2h_robot.synth.corpus as corpus

    def full_disk(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(corpus, "save_clip", full_disk)
    out = tmp_path / "a" / "b" / "corpus"
    assert main(_synth(out)) == 2
    assert "No space left on device" in _err(capsys)
    assert sorted(tmp_path.iterdir()) == []  # a, a/b and the corpus folder were made by this run: all gone
    (tmp_path / "mine").mkdir()  # a folder that was there before stays
    assert main(_synth(tmp_path / "mine")) == 2
    assert (tmp_path / "mine").is_dir()


def test_a_failed_run_keeps_what_it_wrote(tmp_path):
    from b2h_robot.common.paths import output_folder

    out = tmp_path / "new" / "c"
    with pytest.raises(RuntimeError), output_folder(out) as folder:
        (folder / "empty_sub").mkdir()
        (folder / "kept.txt").write_text("x")
        raise RuntimeError("later failure")
    assert (out / "kept.txt").is_file() and not (out / "empty_sub").exists()


def test_synth_still_writes_a_corpus(tmp_path, capsys):
    assert main(_synth(tmp_path / "c", "--seed", "0", "--idle-share", "0")) == 2  # ignored without --idle-arms
    assert "--idle-share 0: only with --idle-arms" in capsys.readouterr().err and not (tmp_path / "c").exists()
    assert main(_synth(tmp_path / "c", "--seed", "0")) == 0
    assert (tmp_path / "c" / "corpus.json").is_file()
    assert len(list((tmp_path / "c").glob("speaker_00/clip_*.npz"))) == 1
