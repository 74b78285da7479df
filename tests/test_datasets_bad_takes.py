"""Bad takes and almost-right roots of the dataset layouts: a bad Body2Hands take is skipped and named like
the other readers' (in memory and with ``--mmap``), an AMASS tree of shape files only, a BEAT2 split of
``additional`` takes only, and what ``--mmap`` says about a folder of clips.  Trees built by ``dataset_trees``."""

from __future__ import annotations

import shutil
from pathlib import Path

import dataset_trees as trees
import numpy as np
import pytest

from b2h_robot.cli.main import main
from b2h_robot.formats.body2hands import body2hands_dirs, body2hands_problem
from b2h_robot.formats.clip import ClipFormatError
from b2h_robot.formats.datasets import detect_dataset, mmap_needs_a_root
from b2h_robot.train.data_sources import split_from_datasets

TINY = ["--epochs", "1", "--size", "16", "--batch-size", "4", "--threads", "1", "--dropout", "0.0",
        "--max-steps-per-epoch", "1"]


def _release_with_a_bad_speaker(tmp_path: Path, how: str = "empty") -> tuple[Path, Path]:
    """``video_data/`` with the good speakers conan and oliver and a speaker ``bad``; returns (root, bad folder)."""
    trees.write_body2hands(tmp_path, speakers=("conan", "oliver", "bad"))
    root = tmp_path / "video_data"
    bad = root / "bad" / "train"
    _spoil(bad, how)
    return root, bad


def _spoil(bad: Path, how: str) -> None:
    if how == "empty":
        for name in ("full_bodies2.npy", "full_hands2.npy"):
            (bad / name).write_bytes(b"")
    elif how == "truncated":
        raw = (bad / "full_hands2.npy").read_bytes()
        (bad / "full_hands2.npy").write_bytes(raw[: len(raw) // 2])
    elif how == "windows":
        np.save(bad / "full_hands2.npy", np.load(bad / "full_hands2.npy")[:-1])
    elif how == "flat":  # frames, not windows: (N, C) read as a window count mismatch before
        np.save(bad / "full_bodies2.npy", np.zeros((6, 36), np.float32))
        np.save(bad / "full_hands2.npy", np.zeros((6, 252), np.float32))
    elif how == "shape":
        np.save(bad / "full_hands2.npy", np.zeros((6, 64, 100), np.float32))
    elif how == "none":
        np.save(bad / "full_bodies2.npy", np.zeros((0, 64, 36), np.float32))
        np.save(bad / "full_hands2.npy", np.zeros((0, 64, 252), np.float32))
    elif how == "missing":
        (bad / "full_hands2.npy").unlink()
    else:
        raise AssertionError(how)


# ---------------------------------------------------------------------------------------- Body2Hands


@pytest.mark.parametrize(
    ("how", "file", "reason"),
    [
        ("empty", "full_bodies2.npy", "an empty file"),
        ("truncated", "full_hands2.npy", "not a readable"),
        ("windows", "full_hands2.npy", "5 windows of 64 frames, but full_bodies2.npy holds 6 of 64"),
        ("flat", "full_bodies2.npy", "expected windows of shape (N, T, 36), got shape (6, 36)"),
        ("shape", "full_hands2.npy", "expected shape (N, T, 252)"),
        ("none", "full_bodies2.npy", "no windows"),
        ("missing", "full_hands2.npy", "file not found"),
    ],
)
def test_body2hands_bad_take_is_named_with_its_file_and_reason(tmp_path, how, file, reason):
    root, bad = _release_with_a_bad_speaker(tmp_path, how)
    where, why = body2hands_problem(bad)
    assert where.name == file and where.is_relative_to(bad) and reason in why
    assert body2hands_problem(root / "conan" / "train") is None


def test_body2hands_bad_take_is_skipped_and_named_and_the_others_are_split(tmp_path, capsys):
    root, bad = _release_with_a_bad_speaker(tmp_path)
    ds = detect_dataset(root)
    assert ds.info.key == "body2hands" and ds.speakers() == ["conan", "oliver"]
    assert ds.skipped == [(str(bad / "full_bodies2.npy"), "an empty file, not an .npy array file")]
    split = split_from_datasets([ds], fps=30.0, seed=0)
    used = {c.group for p in ("train", "val", "test") for c in getattr(split, p)}
    assert used == {"conan", "oliver"} and split.train
    err = capsys.readouterr().err
    assert f"skipped {bad / 'full_bodies2.npy'}: an empty file" in err
    assert err.count(f"skipped {bad / 'full_bodies2.npy'}") == 1  # named once, however often the folder is listed
    assert body2hands_dirs(root) == [root / "conan" / "train", root / "oliver" / "train"]


def test_two_independent_body2hands_scans_in_one_process_each_name_their_skipped_takes(tmp_path, capsys):
    """The "skipped" lines belong to a scan, not to the process: a second scan (another command run in-process,
    eval after train) names the bad take again; one scan listed twice names it once."""
    root, bad = _release_with_a_bad_speaker(tmp_path)
    line = f"skipped {bad / 'full_bodies2.npy'}: an empty file, not an .npy array file"
    good = [root / "conan" / "train", root / "oliver" / "train"]
    assert body2hands_dirs(root) == good
    assert capsys.readouterr().err.count(line) == 1
    assert body2hands_dirs(root) == good  # an independent scan: reports its own skipped take
    assert capsys.readouterr().err.count(line) == 1
    from b2h_robot.formats.body2hands import Body2HandsScan

    scan = Body2HandsScan(root)
    assert scan.listed() == good and scan.listed() == good
    assert capsys.readouterr().err.count(line) == 1  # once per scan, however often it is listed


def test_body2hands_without_a_usable_take_is_refused_naming_the_first_bad_file(tmp_path):
    root, bad = _release_with_a_bad_speaker(tmp_path)
    for spk in ("conan", "oliver"):
        _spoil(root / spk / "train", "windows")
    with pytest.raises(ClipFormatError, match=r"no usable Body2Hands take \(3 skipped; first: .*bad/train/"
                                              r"full_bodies2.npy: an empty file"):
        detect_dataset(root)
    assert len(body2hands_dirs(root)) == 3  # nothing usable: all listed, so that reading one names its file


@pytest.mark.parametrize("mmap", [False, True])
def test_train_skips_a_bad_body2hands_take_and_names_it(tmp_path, capsys, mmap):
    pytest.importorskip("torch")
    root, bad = _release_with_a_bad_speaker(tmp_path)
    out = tmp_path / "run"
    extra = ["--mmap"] if mmap else []
    assert main(["train", *extra, "--data", str(root), "--out", str(out), *TINY]) == 0
    err = capsys.readouterr().err
    assert f"skipped {bad / 'full_bodies2.npy'}: an empty file, not an .npy array file" in err
    assert "Traceback" not in err and (out / "last.pt").is_file()
    if mmap:
        assert not any("bad" in d.name for d in (out / "mmap_cache").iterdir())
    # the run's record of its data lists the skipped take too, not only stderr
    import json

    (rec,) = json.loads((out / "split.json").read_text())["datasets"]
    reason = "an empty file, not an .npy array file"
    assert rec["skipped"] == [{"file": str(bad / "full_bodies2.npy"), "reason": reason}]


@pytest.mark.parametrize("mmap", [False, True])
def test_train_on_a_release_of_empty_npy_files_names_the_file_in_one_line(tmp_path, capsys, mmap):
    pytest.importorskip("torch")
    trees.write_body2hands(tmp_path, speakers=("conan",))
    root = tmp_path / "video_data"
    _spoil(root / "conan" / "train", "empty")
    extra = ["--mmap"] if mmap else []
    assert main(["train", *extra, "--data", str(root), "--out", str(tmp_path / "run"), *TINY]) == 2
    *_, last, hint = capsys.readouterr().err.strip().splitlines()  # cli.main's one message and its hint line
    assert last == (f"b2h-robot train: {root}: no usable Body2Hands take (1 skipped; first: "
                    f"{root / 'conan' / 'train' / 'full_bodies2.npy'}: an empty file, not an .npy array file)")
    assert hint.strip() == "(B2H_TRACEBACK=1 shows the traceback)"


# -------------------------------------------------------------------------------------------- AMASS


def test_amass_tree_of_shape_files_only_is_amass_without_takes(tmp_path, capsys):
    root = tmp_path / "amass"
    for sub in ("TCDHands/subject01", "TCDHands/subject02"):
        (root / sub).mkdir(parents=True)
        np.savez(root / sub / "shape.npz", betas=np.zeros(16), gender="male")
    for target in (root, root / "TCDHands"):  # the folder of subsets, or one subset
        with pytest.raises(ClipFormatError) as e:
            detect_dataset(target)
        msg = str(e.value)
        assert msg.startswith(f"{target}: no AMASS takes (*_poses.npz / *_stageii.npz)")
        assert "only shape.npz files" in msg and "2 subject folder(s)" in msg
        assert str(root / "TCDHands" / "subject01" / "shape.npz") in msg
    pytest.importorskip("torch")
    assert main(["train", "--data", str(root), "--out", str(tmp_path / "run"), *TINY]) == 2
    assert "only shape.npz files, which hold body shapes, not motion" in capsys.readouterr().err


def test_amass_shape_files_beside_takes_still_read_as_before(tmp_path):
    trees.write_amass(tmp_path / "amass")
    (tmp_path / "amass" / "TCDHands" / "subject09").mkdir()
    np.savez(tmp_path / "amass" / "TCDHands" / "subject09" / "shape.npz", betas=np.zeros(16))
    ds = detect_dataset(tmp_path / "amass")
    assert ds.info.key == "amass" and "TCDHands/subject09" not in ds.speakers() and "GRAB/s1" in ds.speakers()


def test_a_folder_of_clips_is_not_taken_for_amass(tmp_path, gesture_clip):
    (tmp_path / "corp" / "s1").mkdir(parents=True)
    shutil.copy(gesture_clip, tmp_path / "corp" / "s1" / "a.npz")
    assert detect_dataset(tmp_path / "corp") is None


# -------------------------------------------------------------------------------------------- BEAT2


def _beat2_with_types(root: Path, kind) -> dict[str, str]:
    types = trees.write_beat2(root, seconds=3.0)
    types = {t: kind(i, v) for i, (t, v) in enumerate(types.items())}
    (root / "train_test_split.csv").write_text("id,type\n" + "".join(f"{t},{v}\n" for t, v in types.items()))
    return types


def test_beat2_with_every_take_additional_says_why_nothing_is_left(tmp_path, capsys):
    root = tmp_path / "beat_english_v2.0.0"
    _beat2_with_types(root, lambda i, v: "additional")
    with pytest.raises(ClipFormatError) as e:
        detect_dataset(root)
    assert str(e.value) == (f"{root / 'train_test_split.csv'}: all 12 takes in smplxflame_30/ are of type "
                            "'additional', which are not used for training or test (only train, val and test are), "
                            "so no take is left to train on")
    pytest.importorskip("torch")
    assert main(["train", "--data", str(root), "--out", str(tmp_path / "run"), *TINY]) == 2
    err = capsys.readouterr().err
    assert "all 12 takes in smplxflame_30/ are of type 'additional'" in err and "0 skipped" not in err


def test_beat2_without_train_takes_notes_what_the_split_holds(tmp_path):
    root = tmp_path / "beat_english_v2.0.0"
    _beat2_with_types(root, lambda i, v: "test" if i % 3 == 0 else "additional")
    ds = detect_dataset(root)
    assert len(ds.takes) == 4 and {t.part for t in ds.takes} == {"test"}
    assert any("no take of type 'train' among the 12 takes" in n and "4 test; 8 of type 'additional'" in n
               for n in ds.notes)
    normal = tmp_path / "normal"
    trees.write_beat2(normal, seconds=3.0)
    assert not any("no take of type 'train'" in n for n in detect_dataset(normal).notes)


# ------------------------------------------------------------------------------------ --mmap on clips


def test_mmap_message_for_clips_names_the_dataset_kinds(tmp_path, gesture_clip):
    for sub, name in (("s1", "a.npz"), ("s2", "b.npz")):
        (tmp_path / "corp" / sub).mkdir(parents=True)
        shutil.copy(gesture_clip, tmp_path / "corp" / sub / name)
    msg = mmap_needs_a_root(tmp_path / "corp")
    assert msg.startswith(f"{tmp_path / 'corp'}: --mmap needs a dataset root (BEAT2, ZeroEGGS, GENEA, AMASS or a "
                          "Body2Hands video_data/ folder")
    assert "a folder of 2 clip file(s)" in msg and msg.endswith("train on it without --mmap")
    assert "a clip file, not a dataset root" in mmap_needs_a_root(tmp_path / "corp" / "s1" / "a.npz")
    (tmp_path / "nothing").mkdir()
    assert "holds no clip files" in mmap_needs_a_root(tmp_path / "nothing")


def test_train_mmap_on_a_folder_of_clips_says_mmap_needs_a_dataset_root(tmp_path, gesture_clip, capsys):
    pytest.importorskip("torch")
    (tmp_path / "corp" / "s1").mkdir(parents=True)
    shutil.copy(gesture_clip, tmp_path / "corp" / "s1" / "a.npz")
    assert main(["train", "--mmap", "--data", str(tmp_path / "corp"), "--out", str(tmp_path / "r"), *TINY]) == 2
    err = capsys.readouterr().err
    assert "--mmap needs a dataset root" in err and "train on it without --mmap" in err and "Traceback" not in err
    assert "cached in" not in err  # QA: it first said the windows were being cached, then refused the folder
