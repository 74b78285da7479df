"""`b2h-robot train`'s inputs: options checked (named as typed) before any data is read, run folders never
silently replaced, the same clip never read twice, a diverged run reported as a failure, strict JSON out."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training needs the train extra (torch)")
pytest.importorskip("onnx")

from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.evaluate.dataset import collect_clips, resample_clip  # noqa: E402
from b2h_robot.model.generator import max_threads  # noqa: E402
from b2h_robot.train.trainer import Trainer, TrainingDiverged, load_checkpoint  # noqa: E402

TINY = ["--epochs", "1", "--max-steps-per-epoch", "2", "--size", "16", "--threads", "1", "--batch-size", "4"]
RUN_FILES = ("last.pt", "best.pt", "train_log.jsonl")


@pytest.fixture(scope="module")
def corp(tmp_path_factory):
    """Three speakers of 12 s each (speaker_00..02), made by the synth command."""
    root = tmp_path_factory.mktemp("corpus") / "corp"
    assert main(["synth", "--speakers", "3", "--minutes", "0.2", "--out", str(root)]) == 0
    return root


def _train(capsys, *argv):
    capsys.readouterr()
    rc = main(["train", *map(str, argv)])
    got = capsys.readouterr()
    return rc, got.out, got.err


def _strict_json(text: str) -> dict:
    def refuse(name):
        raise AssertionError(f"not strict JSON: {name}")

    return json.loads(text.strip().splitlines()[-1], parse_constant=refuse)


def _snapshot(folder):
    return {n: ((folder / n).read_bytes(), (folder / n).stat().st_mtime_ns) for n in RUN_FILES}


def _refused_up_front(rc, err, *words, out=None):
    """Exit 2, the standard one-line message with ``words``, no data read, no --out folder left behind."""
    assert rc == 2, err
    line = next((x for x in err.splitlines() if x.startswith("b2h-robot train: ")), None)
    assert line is not None, err
    for w in words:
        assert w in line, (w, line)
    assert "Traceback" not in err
    assert "data: " not in err, "the data was read before the option was checked"
    if out is not None:
        assert not out.exists(), f"{out} was left behind"
    return line


# -- 1. an existing run folder -------------------------------------------------------------------------------------


def test_rerun_into_a_run_folder_is_refused_and_leaves_it_untouched(corp, tmp_path, capsys):
    out = tmp_path / "r"
    rc, stdout, err = _train(capsys, "--data", corp, "--out", out, *TINY)
    assert rc == 0, err
    before = _snapshot(out)
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY)
    line = _refused_up_front(rc, err, f"--out {out} holds a run", "last.pt", "pass --resume")
    assert "another --out" in line
    assert _snapshot(out) == before  # checkpoints and log exactly as they were
    # --resume continues it: one more epoch appended to the same log
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY[2:], "--epochs", "2", "--resume")
    assert rc == 0, err
    log = [json.loads(x) for x in (out / "train_log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in log] == [1, 2]
    # a folder holding only a log is a run too
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "train_log.jsonl").write_text("{}\n")
    rc, _, err = _train(capsys, "--data", corp, "--out", lone, *TINY)
    _refused_up_front(rc, err, "holds a run (train_log.jsonl)")
    assert (lone / "train_log.jsonl").read_text() == "{}\n"


def test_the_distributed_entry_makes_the_same_checks(corp, tmp_path, capsys):
    """``python -m b2h_robot.train.distributed`` (what torchrun runs) refuses what ``b2h-robot train`` refuses, before
    any process group or data: an existing run folder, an option out of range, a missing --resume checkpoint."""
    from b2h_robot.train.distributed import main as ddp_main

    out = tmp_path / "r"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY)
    assert rc == 0, err
    before = _snapshot(out)
    prog = "python -m b2h_robot.train.distributed: "
    for argv, words in (([*TINY], f"--out {out} holds a run"),
                        ([*TINY[:1], "0", *TINY[2:]], "--epochs 0: expected"),
                        ([*TINY, "--resume"], None)):  # fmt: skip
        target = out if words else tmp_path / "fresh"
        capsys.readouterr()
        rc = ddp_main(["--data", str(corp), "--out", str(target), *argv])
        err = capsys.readouterr().err
        assert rc == 2 and err.startswith(prog) and "Traceback" not in err, err
        assert words is None or words in err, err
        assert "data: " not in err
    assert _snapshot(out) == before
    assert not (tmp_path / "fresh").exists()  # the refused --resume left no folder behind


# -- 2. the same data twice ----------------------------------------------------------------------------------------


def test_repeated_and_overlapping_data_paths_are_read_once(corp, tmp_path, capsys):
    out = tmp_path / "r"
    rc, _, err = _train(capsys, "--data", corp, corp, corp / "speaker_00", corp / "speaker_01" / "clip_000.npz",
                        "--out", out, *TINY)  # fmt: skip
    assert rc == 0, err
    assert "note: --data names the same data more than once" in err
    assert f"{corp} (given twice)" in err and f"{corp / 'speaker_00'} (inside {corp})" in err
    assert "data: 3 clips" in err
    ck = load_checkpoint(out / "last.pt")
    assert ck["data"]["train"]["clips"] + ck["data"]["val"]["clips"] == 3
    assert not set(ck["data"]["train"]["groups"]) & set(ck["data"]["val"]["groups"])


def test_collect_clips_reads_a_file_reached_twice_once(corp, tmp_path, capsys):
    clip = corp / "speaker_01" / "clip_000.npz"
    got = collect_clips([corp, clip, corp / "speaker_01"], what="--data")
    assert len(got) == 3 and len({c.name for c in got}) == 3
    err = capsys.readouterr().err
    assert err.count("note:") == 1, err
    assert (f"note: --data names the same data more than once; read once, dropped: {clip} (inside {corp}), "
            f"{corp / 'speaker_01'} (inside {corp})") in err
    # a file reached through a link from another given folder: the same file, read once
    links = tmp_path / "links"
    links.mkdir()
    (links / "again.npz").symlink_to(clip)
    got = collect_clips([corp, links])
    assert len(got) == 3
    err = capsys.readouterr().err
    assert f"note: the list of paths names the same data more than once; read once, dropped: {links / 'again.npz'} " \
           f"(the same as {clip})" in err


def test_drop_repeated_paths_names_why_each_is_dropped(corp, tmp_path):
    from b2h_robot.common.paths import drop_repeated_paths

    inner = corp / "speaker_00"
    kept, dropped = drop_repeated_paths([inner, str(corp), corp / "speaker_00" / ".." / "speaker_00", corp,
                                         tmp_path / "missing", tmp_path / "missing"])  # fmt: skip
    assert kept == [str(corp), tmp_path / "missing"]  # as given, in order; a folder given later still holds inner
    assert dropped == [f"{inner} (inside {corp})", f"{corp / 'speaker_00' / '..' / 'speaker_00'} (inside {corp})",
                       f"{corp} (given twice)", f"{tmp_path / 'missing'} (given twice)"]
    assert drop_repeated_paths([corp / "speaker_00", corp / "speaker_01"]) == ([corp / "speaker_00",
                                                                              corp / "speaker_01"], [])
    link = tmp_path / "corp_link"
    link.symlink_to(corp, target_is_directory=True)
    assert drop_repeated_paths([corp, link]) == ([corp], [f"{link} (the same as {corp})"])


def test_one_note_names_at_most_five_dropped_paths(capsys):
    from b2h_robot.common.paths import note_repeated_paths

    note_repeated_paths([], "--data")
    assert capsys.readouterr().err == ""
    note_repeated_paths([f"p{i} (given twice)" for i in range(7)], "--data")
    assert capsys.readouterr().err == ("note: --data names the same data more than once; read once, dropped: "
                                       + ", ".join(f"p{i} (given twice)" for i in range(5)) + " and 2 more\n")


# -- 3. output paths checked first ---------------------------------------------------------------------------------


def test_export_and_out_are_checked_before_the_data(corp, tmp_path, capsys):
    afile = tmp_path / "afile.txt"
    afile.write_text("keep me")
    folder = tmp_path / "folder"
    folder.mkdir()
    out = tmp_path / "new" / "run"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY, "--export", folder)
    _refused_up_front(rc, err, "--export", str(folder), "is a folder", out=tmp_path / "new")
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY, "--export", afile / "m.onnx")
    _refused_up_front(rc, err, "--export", str(afile), "a file", out=tmp_path / "new")
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY, "--export", out / "best.pt")
    _refused_up_front(rc, err, "--export", "best.pt", out=tmp_path / "new")
    rc, _, err = _train(capsys, "--data", corp, "--out", afile, *TINY)
    _refused_up_front(rc, err, f"--out {afile}: is a file, expected a folder")
    rc, _, err = _train(capsys, "--data", corp, "--out", afile / "r", *TINY)
    _refused_up_front(rc, err, "--out", str(afile), "a file")
    assert afile.read_text() == "keep me"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY, "--resume")
    _refused_up_front(rc, err, f"--resume: {out / 'last.pt'} does not exist", out=tmp_path / "new")


def test_a_failed_run_removes_only_the_empty_folders_it_made(corp, tmp_path, capsys):
    bad = tmp_path / "bad"
    bad.mkdir()
    np.savez(bad / "c.npz", arms=np.zeros((10, 5, 3)))  # read after the options: the run fails on it
    out = tmp_path / "made" / "run"
    rc, _, err = _train(capsys, "--data", bad, "--out", out, *TINY, "--export", tmp_path / "e" / "m.onnx")
    assert rc == 2 and "c.npz" in err
    assert not (tmp_path / "made").exists() and not (tmp_path / "e").exists()
    kept = tmp_path / "kept"  # a folder that was there before stays
    kept.mkdir()
    rc, _, err = _train(capsys, "--data", bad, "--out", kept, *TINY)
    assert rc == 2 and kept.is_dir()


# -- 4. non-finite losses ------------------------------------------------------------------------------------------


def test_a_diverging_run_fails_and_keeps_the_last_finite_epoch(corp, tmp_path, capsys, monkeypatch):
    step = Trainer.generator_step

    def nan_from_epoch_2(self, *a, **kw):
        logs = step(self, *a, **kw)
        if self.epoch >= 1:  # one epoch done: the second one diverges
            logs["l1"] = float("nan")
        return logs

    monkeypatch.setattr(Trainer, "generator_step", nan_from_epoch_2)
    out = tmp_path / "r"
    rc, stdout, err = _train(capsys, "--data", corp, "--out", out, *TINY[2:], "--epochs", "3")
    assert rc == 1, err  # a failure while running, not a wrong input
    line = err.strip().splitlines()[-1]
    assert line.startswith("b2h-robot train: epoch 2, step 1: the training loss is not finite (l1=nan)")
    assert "still holds epoch 1" in line
    assert stdout.strip() == ""  # no success summary
    assert int(load_checkpoint(out / "last.pt")["epoch"]) == 1
    assert len((out / "train_log.jsonl").read_text().splitlines()) == 1


def test_a_non_finite_validation_loss_stops_the_run(corp, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(Trainer, "validate", lambda self: float("inf"))
    out = tmp_path / "r"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY)
    assert rc == 1
    assert "epoch 1, the validation loss is not finite (val_l1=inf)" in err
    assert "no checkpoint was written" in err
    assert not out.exists()  # nothing finished: the empty folder it made is gone


def test_diverged_is_not_a_user_input_error():
    from b2h_robot.cli.main import _user_error

    assert _user_error(TrainingDiverged("x")) is None  # never reported as a wrong option (exit 2)


def test_nothing_validated_prints_null_and_says_why(corp, tmp_path, capsys):
    rc, stdout, err = _train(capsys, "--data", corp, "--out", tmp_path / "r", *TINY, "--val-fraction", "0")
    assert rc == 0, err
    summary = _strict_json(stdout)
    assert summary["best_val_l1"] is None and "no validation" in summary["best_val_l1_note"]
    assert "note: best_val_l1 is null" in err


# -- 5. option ranges ----------------------------------------------------------------------------------------------

BAD_OPTIONS = [
    (["--epochs", "0"], "--epochs 0: expected an integer >= 1"),
    (["--batch-size", "0"], "--batch-size 0: expected an integer >= 1"),
    (["--batch-size", "1", "--adv-every", "1"], "--batch-size 1: expected at least 2 with adversarial epochs"),
    (["--size", "0"], "--size 0: expected an integer >= 1"),
    (["--dropout", "1"], "--dropout 1: expected a rate from 0 to below 1"),
    (["--dropout", "-0.1"], "--dropout -0.1"),
    (["--lr", "0"], "--lr 0: expected a finite number > 0"),
    (["--lr", "nan"], "--lr nan"),
    (["--fps", "0"], "--fps must be a plausible frame rate, 1 to 1000 fps, got 0"),
    (["--fps", "-30"], "--fps must be a plausible frame rate, 1 to 1000 fps, got -30"),
    (["--fps", "inf"], "--fps must be a plausible frame rate, 1 to 1000 fps, got inf"),
    (["--fps", "1000.5"], "--fps must be a plausible frame rate, 1 to 1000 fps, got 1000.5"),
    (["--seed", "-1"], "--seed -1: expected an integer from 0"),
    (["--max-steps-per-epoch", "0"], "--max-steps-per-epoch 0: expected an integer >= 1"),
    (["--time-budget-min", "0"], "--time-budget-min 0: expected a finite number of minutes > 0"),
    (["--time-budget-min", "nan"], "--time-budget-min nan"),
    (["--threads", "0"], "--threads 0: expected an integer from 1"),
    (["--threads", str(max_threads() + 1)], f"--threads {max_threads() + 1}: expected an integer from 1 to "
                                             f"{max_threads()}"),
    (["--adv-every", "-1"], "--adv-every -1: expected an integer >= 0"),
    (["--adv-weight", "nan"], "--adv-weight nan: expected a finite number >= 0"),
    (["--adv-weight", "-1"], "--adv-weight -1"),
    (["--vel-weight", "inf"], "--vel-weight inf"),
    (["--speed-weight", "nan"], "--speed-weight nan"),
    (["--input-offset", "-1"], "--input-offset -1"),
    (["--val-fraction", "1"], "--val-fraction 1: expected a share from 0 to below 1"),
    (["--val-fraction", "nan"], "--val-fraction nan"),
    (["--ema-decay", "1"], "--ema-decay 1: expected a number from 0"),
    (["--ema-decay", "nan"], "--ema-decay nan"),
    (["--backend", "gloo"], "--backend gloo is only used with --distributed"),
    (["--test-speakers", "speaker_00", "--val-speakers", "speaker_00"],
     "--test-speakers and --val-speakers both name ['speaker_00']"),
]


@pytest.mark.parametrize(("extra", "words"), BAD_OPTIONS, ids=[" ".join(e) for e, _ in BAD_OPTIONS])
def test_out_of_range_options_are_refused_naming_the_option(corp, tmp_path, capsys, extra, words):
    out = tmp_path / "r"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY, *extra)
    _refused_up_front(rc, err, words, out=out)


def test_threads_are_bounded_by_the_cpus_this_process_may_use(corp, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)  # a container pinned to 1 CPU
    out = tmp_path / "r"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY[:6], "--threads", "2")
    _refused_up_front(rc, err, "--threads 2: expected an integer from 1 to 1 (this machine's CPUs)", out=out)


def test_resample_refuses_a_rate_that_is_not_positive(corp):
    clip = collect_clips([corp / "speaker_00"])[0].clip
    for bad in (0.0, -30.0, float("nan")):
        with pytest.raises(ValueError, match="positive, finite frame rate"):
            resample_clip(clip, bad)


# -- 6. and 7. messages in the user's words, through the standard line ----------------------------------------------


@pytest.mark.parametrize(("extra", "words"), [
    (["--val-speakers", "nobody"], "--val-speakers ['nobody'] not found"),
    (["--test-speakers", "nobody"], "--test-speakers ['nobody'] not found"),
    (["--test-speakers", "speaker_00", "speaker_01", "speaker_02"], "no speaker is left to train on: --test-speakers "
                                                                    "names every speaker"),
    (["--test-speakers", "speaker_00", "speaker_01", "--val-speakers", "speaker_02"], "no speaker is left to train on"),
])  # fmt: skip
def test_split_messages_name_the_options(corp, tmp_path, capsys, extra, words):
    rc, _, err = _train(capsys, "--data", corp, "--out", tmp_path / "r", *TINY, *extra)
    assert rc == 2
    line = next(x for x in err.splitlines() if x.startswith("b2h-robot train: "))
    assert words in line
    for internal in ("val_groups", "test_groups", "val_fraction", "give more data"):
        assert internal not in line
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(("extra", "words"), [
    (["--teacher-window", "32"], "--teacher-window 32 needs --teacher"),
    (["--teacher-window", "30", "--teacher", "T"], "--teacher-window 30: expected 0 (off) or a multiple of 4"),
    (["--teacher-tail", "4"], "--teacher-tail 4 needs --teacher-window"),
    (["--resume", "--init", "T"], "--resume and --init exclude each other"),
    (["--mmap", "--mirror"], "--mirror and --tempo need the in-memory loader"),
    (["--init", "missing.pt"], "--init: no such file or folder"),
])  # fmt: skip
def test_conflicts_go_through_the_standard_line(corp, tmp_path, capsys, extra, words):
    extra = [str(tmp_path / "t.pt") if a == "T" else a for a in extra]
    (tmp_path / "t.pt").write_bytes(b"")
    out = tmp_path / "r"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY, *extra)
    _refused_up_front(rc, err, words, out=out)


# -- 8. and 9. checkpoints that do not fit this run ----------------------------------------------------------------


@pytest.fixture(scope="module")
def run16(corp, tmp_path_factory):
    """A finished one-epoch run of a --size 16 network at 30 fps."""
    out = tmp_path_factory.mktemp("runs") / "r16"
    assert main(["train", "--data", str(corp), "--out", str(out), *TINY]) == 0
    return out


def test_resume_with_another_size_names_the_differing_fields(corp, run16, capsys):
    before = _snapshot(run16)
    rc, _, err = _train(capsys, "--data", corp, "--out", run16, *TINY[:4], "--size", "32", "--upsample", "transposed",
                        "--threads", "1", "--resume")  # fmt: skip
    line = _refused_up_front(rc, err, "--resume", "size 16 (this run 32)", "upsample 'linear' (this run 'transposed')",
                             "pass --size 16 --upsample linear")  # fmt: skip
    assert "in_dim" not in line and "{" not in line  # no config dicts
    assert _snapshot(run16) == before


def test_init_with_another_size_names_the_field(corp, run16, tmp_path, capsys):
    out = tmp_path / "ft"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY[:4], "--size", "32", "--threads", "1",
                        "--init", run16 / "last.pt")  # fmt: skip
    line = _refused_up_front(rc, err, "--init", "generator config", "size 16 (this run 32)", "pass --size 16", out=out)
    assert "{" not in line


def test_a_teacher_at_another_frame_rate_is_refused(corp, run16, tmp_path, capsys):
    out = tmp_path / "student"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY, "--fps", "60", "--teacher", run16 / "best.pt")
    _refused_up_front(rc, err, "--teacher", "trained at 30 fps", "--fps 60", out=out)
    # the same teacher at its own rate teaches
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY, "--teacher", run16 / "best.pt")
    assert rc == 0, err


def test_each_checkpoint_a_run_starts_from_is_read_once(corp, run16, tmp_path, capsys, monkeypatch):
    """The checkpoints checked before the data is read (--init, --teacher, --resume's last.pt) are the ones the
    trainer uses: each file is read once."""
    from pathlib import Path

    from b2h_robot.train import trainer as trainer_mod

    reads: list[Path] = []
    read = trainer_mod.load_weights_only
    monkeypatch.setattr(trainer_mod, "load_weights_only", lambda p: reads.append(Path(p)) or read(p))
    out = tmp_path / "ft"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY, "--init", run16 / "last.pt",
                        "--teacher", run16 / "best.pt")  # fmt: skip
    assert rc == 0, err
    assert sorted(reads) == [run16 / "best.pt", run16 / "last.pt"]
    assert "initialised from" in err
    reads.clear()
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY[2:], "--epochs", "2", "--resume")
    assert rc == 0, err
    assert reads == [out / "last.pt"] and "resumed from" in err


def test_a_checkpoint_that_cannot_be_written_is_a_failure_while_running(corp, tmp_path, capsys, monkeypatch):
    """A full disk while training is exit 1 (a failure while running), not 2 (a user's mistake), in one line (the
    distributed entry's: tests/test_distributed.py)."""
    import torch

    def full_disk(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", full_disk)
    rc, _, err = _train(capsys, "--data", corp, "--out", tmp_path / "r", *TINY)
    assert rc == 1 and "b2h-robot train: [Errno 28] No space left on device" in err and "Traceback" not in err
    assert "OUT/last.pt, if there is one, is the last epoch written" in err


def test_a_real_short_checkpoint_write_is_exit_1_and_leaves_no_partial_file(corp, tmp_path):
    """A checkpoint write cut short for real (a file size limit, as a full disk: torch's zip writer raises a
    RuntimeError, not an OSError) is the one-line failure of exit 1, and the partial last.pt.tmp is removed."""
    import resource
    import subprocess
    import sys

    def limit() -> None:  # Python ignores SIGXFSZ, so a write past the limit fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))

    out = tmp_path / "r"
    p = subprocess.run([sys.executable, "-m", "b2h_robot", "train", "--data", str(corp), "--out", str(out), *TINY],
                       preexec_fn=limit, capture_output=True, text=True, timeout=300)
    last = p.stderr.strip().splitlines()[-1]
    assert p.returncode == 1, p.stderr
    assert last.startswith(f"b2h-robot train: {out / 'last.pt'}: the checkpoint could not be written"), last
    assert "OUT/last.pt, if there is one, is the last epoch written" in last and "Traceback" not in p.stderr
    assert not list(out.glob("*.tmp")) and not (out / "last.pt").exists()


def test_resume_applies_this_runs_lr_and_records_the_one_used(corp, tmp_path, capsys):
    """--resume --lr X trains on at X and the checkpoint's config says X (the optimiser's saved state used to put
    the old rate back silently while the config recorded X)."""
    out = tmp_path / "r"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY)
    assert rc == 0, err
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY[2:], "--epochs", "2", "--resume", "--lr", "0.003")
    assert rc == 0, err
    ck = load_checkpoint(out / "last.pt")
    assert ck["epoch"] == 2 and ck["config"]["lr"] == 0.003
    assert {g["lr"] for k in ("g_optimizer", "d_optimizer") for g in ck[k]["param_groups"]} == {0.003}
    assert "learning rate 0.003 (--lr) from here on; the run was trained at 0.0001" in err
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY[2:], "--epochs", "3", "--resume", "--lr", "0.003")
    assert rc == 0 and "learning rate" not in err


@pytest.mark.parametrize("epochs", ["1", "2"])
def test_resume_with_no_epochs_left_is_refused_and_leaves_the_run_untouched(corp, tmp_path, capsys, epochs):
    """--resume --epochs N with N at or below the epochs done trained nothing and exited 0 in silence; it is a wrong
    input: one line naming last.pt, the epochs done and what to give, exit 2, the run folder as it was."""
    out = tmp_path / "r"
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY[2:], "--epochs", "2")
    assert rc == 0, err
    before = _snapshot(out)
    files = sorted(p.name for p in out.iterdir())
    rc, stdout, err = _train(capsys, "--data", corp, "--out", out, *TINY[2:], "--epochs", epochs, "--resume")
    line = _refused_up_front(rc, err, f"{out / 'last.pt'} has already done 2 epochs", f"--epochs {epochs} trains "
                             "nothing: give --epochs above 2")
    assert "(to export" not in line and stdout == ""
    assert _snapshot(out) == before and sorted(p.name for p in out.iterdir()) == files
    rc, _, err = _train(capsys, "--data", corp, "--out", out, *TINY[2:], "--epochs", epochs, "--resume", "--export",
                        tmp_path / "m.onnx")
    line = _refused_up_front(rc, err, "give --epochs above 2", f"b2h-robot export {out / 'best.pt'} --out "
                             f"{tmp_path / 'm.onnx'}")
    assert not (tmp_path / "m.onnx").exists() and _snapshot(out) == before
