"""Datasets in their official layouts: detection, speakers, splits, skipped takes, frame rates, messages.

The trees are built by the tests (``dataset_trees``): procedural clips in the SMPL-X / SMPL+H
parameter layouts of BEAT2 and AMASS, slices of the real ZeroEGGS and GENEA clips of
``../shared/data/real`` in the BVH layouts of ZeroEGGS and GENEA (without ``../shared``: the synthetic
ZeroEGGS-like and GENEA-like rigs of ``test_bvh_convention.py`` driven by a procedural clip).
"""

from __future__ import annotations

import json
from pathlib import Path

import dataset_trees as trees
import numpy as np
import pytest

from b2h_robot.cli.main import main
from b2h_robot.evaluate.dataset import collect_clips, split_clips
from b2h_robot.formats.clip import ClipFormatError, load_clip
from b2h_robot.formats.datasets import detect_dataset, licence_lines, non_commercial_notice
from b2h_robot.train.data_sources import read_dataset_split, split_from_datasets, split_takes


def _takes(split, part: str) -> set[str]:
    return {Path(c.name).stem for c in getattr(split, part)}


def _skipped(split) -> dict[str, str]:
    return {Path(s["file"]).name: s["reason"] for s in split.sources[0]["skipped"]}


# -------------------------------------------------------------------------------------------- BEAT2


def test_beat2_speakers_from_file_names_and_the_official_split(tmp_path):
    types = trees.write_beat2(tmp_path / "beat_english_v2.0.0")
    ds = detect_dataset(tmp_path)  # the release's top folder with one language in it
    assert ds is not None and ds.info.key == "beat2" and ds.root.name == "beat_english_v2.0.0"
    assert ds.speakers() == sorted(trees.BEAT2_SPEAKERS)
    assert ds.has_official_split and ds.info.non_commercial
    split = read_dataset_split(ds, fps=30.0)
    for part in ("train", "val", "test"):
        assert _takes(split, part) == {t for t, v in types.items() if v == part}
    assert "4_lawrence_0_3_3" not in {t.name for t in ds.takes}  # "additional": left out, as the authors do
    rec = split.sources[0]
    assert rec["split"].startswith("official: ") and rec["split"].endswith("train_test_split.csv")
    assert rec["parts"]["test"]["speakers"] == ["scott", "solomon", "wayne"]
    c = split.train[0].clip
    assert c.fps == 30.0 and c.meta["dataset"] == "beat2" and c.meta["speaker"] in trees.BEAT2_SPEAKERS
    assert "CC BY-NC 4.0" in c.meta["licence"]


def test_beat2_missing_split_file_is_named_and_speakers_are_held_out(tmp_path, capsys):
    trees.write_beat2(tmp_path, split_file=False)
    ds = detect_dataset(tmp_path)
    assert not ds.has_official_split
    split = read_dataset_split(ds, fps=30.0, seed=1)
    err = capsys.readouterr().err
    assert f"{tmp_path / 'train_test_split.csv'}: not found" in err and "held-out speakers" in err
    train_spk, val_spk = {c.group for c in split.train}, {c.group for c in split.val}
    assert val_spk and train_spk and not train_spk & val_spk  # whole speakers held out
    assert "held-out speakers" in split.sources[0]["split"]


def test_beat2_nan_and_truncated_takes_are_skipped_with_file_and_reason(tmp_path, capsys):
    trees.write_beat2(tmp_path)
    motion = tmp_path / "smplxflame_30"
    bad = dict(np.load(motion / "1_wayne_0_1_1.npz"))
    bad["poses"][17, 40] = np.nan
    np.savez(motion / "1_wayne_0_1_1.npz", **bad)
    raw = (motion / "2_scott_0_1_1.npz").read_bytes()
    (motion / "2_scott_0_1_1.npz").write_bytes(raw[: len(raw) // 2])  # a download cut short
    split = read_dataset_split(detect_dataset(tmp_path), fps=30.0)
    skipped = _skipped(split)
    assert "non-finite" in skipped["1_wayne_0_1_1.npz"] and "frame 17" in skipped["1_wayne_0_1_1.npz"]
    assert "not a readable .npz" in skipped["2_scott_0_1_1.npz"]
    err = capsys.readouterr().err
    assert f"skipped {motion / '1_wayne_0_1_1.npz'}" in err and f"skipped {motion / '2_scott_0_1_1.npz'}" in err
    assert _takes(split, "train") == {"3_solomon_0_1_1", "4_lawrence_0_1_1"}  # the run goes on without them
    assert "1_wayne_0_1_1" not in split.sources[0]["parts"]["train"]["takes"]


def test_beat2_folder_with_several_languages_asks_for_one(tmp_path):
    for lang in ("english", "chinese"):
        (tmp_path / f"beat_{lang}_v2.0.0" / "smplxflame_30").mkdir(parents=True)
    with pytest.raises(ClipFormatError, match="several BEAT2 languages.*beat_chinese_v2.0.0, beat_english_v2.0.0"):
        detect_dataset(tmp_path)


def test_beat2_split_file_with_a_wrong_header_is_refused_with_the_file(tmp_path):
    trees.write_beat2(tmp_path)
    (tmp_path / "train_test_split.csv").write_text("name,split\n1_wayne_0_1_1,train\n")
    with pytest.raises(ClipFormatError, match=r"train_test_split\.csv: expected the header 'id,type'"):
        detect_dataset(tmp_path)


# ----------------------------------------------------------------------------------------- ZeroEGGS


def test_zeggs_one_speaker_styles_and_the_authors_validation_flags(tmp_path):
    trees.write_zeggs(tmp_path / "data")
    for root in (tmp_path / "data", tmp_path / "data" / "clean"):
        ds = detect_dataset(root)
        assert ds is not None and ds.info.key == "zeggs"
    ds = detect_dataset(tmp_path / "data")
    assert ds.speakers() == ["zeggs_actor"] and ds.split_source.startswith("official: ")
    split = read_dataset_split(ds, fps=30.0)
    assert _takes(split, "val") == {"002_Neutral_1_x_1_0", "007_Sad_1_x_1_0", "012_Happy_1_x_1_0"}
    assert "001_Neutral_0_mirror_x_1_0" in _takes(split, "train")  # the mirrored take goes with its original
    styles = {c.clip.meta["style"] for c in split.train + split.val}
    assert styles == {"Neutral", "Sad", "Happy"}
    c = split.train[0].clip
    assert c.fps == 30.0 and c.meta["resampled_from_fps"] == 60.0 and c.n_frames == 96  # 192 frames at 60 fps
    assert split.sources[0]["resampled"] == []  # 60 fps is ZEGGS's documented rate: nothing to report


def test_zeggs_take_at_another_frame_rate_is_named_and_resampled(tmp_path, capsys):
    trees.write_zeggs(tmp_path / "data")
    src = trees.bvh_source("zeggs")
    from b2h_robot.formats.bvh import BvhMotion, write_bvh

    odd = tmp_path / "data" / "clean" / "013_Happy_2_x_1_0.bvh"
    write_bvh(odd, BvhMotion(src.skeleton, 1.0 / 25.0, src.values[:100].copy()))
    split = read_dataset_split(detect_dataset(tmp_path / "data"), fps=30.0)
    err = capsys.readouterr().err
    assert f"note: {odd}: 25 fps, not the dataset's documented 60 fps; resampled to 30 fps" in err
    assert split.sources[0]["resampled"] == [{"file": str(odd), "from_fps": 25.0, "to_fps": 30.0}]
    clip = next(c.clip for c in split.train if c.name == str(odd))
    assert clip.n_frames == 120  # 4 s


def test_zeggs_without_info_csv_holds_out_whole_sessions(tmp_path, capsys):
    trees.write_zeggs(tmp_path / "data", info_csv=False)
    ds = detect_dataset(tmp_path / "data")
    assert not ds.has_official_split
    parts, how = split_takes(ds, val_fraction=0.5, seed=0)
    assert "held-out sessions" in how
    where = {t.name: p for p, ts in parts.items() for t in ts}
    assert where["001_Neutral_0_mirror_x_1_0"] == where["001_Neutral_0_x_1_0"]
    assert parts["val"] and parts["train"]
    read_dataset_split(ds, fps=30.0)
    assert f"{tmp_path / 'data' / 'info.csv'}: not found" in capsys.readouterr().err


# -------------------------------------------------------------------------------------------- GENEA


def test_genea2023_both_people_official_parts_and_sessions_never_straddle(tmp_path):
    planned = trees.write_genea2023(tmp_path)
    ds = detect_dataset(tmp_path)
    assert ds.info.key == "genea2023"
    split = read_dataset_split(ds, fps=30.0)
    got = {p: _takes(split, p) for p in ("train", "val", "test")}
    excluded = "trn_2023_v0_001_interloctr"  # the metadata says: no finger capture
    assert got["train"] == set(planned["trn"]) - {excluded}
    assert got["val"] == set(planned["val"]) and got["test"] == set(planned["tst"])
    assert {"trn_2023_v0_000_main-agent", "trn_2023_v0_000_interloctr"} <= got["train"]  # both people
    reason = _skipped(split)[f"{excluded}.bvh"]
    assert str(tmp_path / "trn" / "metadata.csv") in reason and "without finger capture" in reason
    speakers = {Path(c.name).stem: c.group for c in split.train}
    assert speakers["trn_2023_v0_000_main-agent"] == "genea_01" and speakers["trn_2023_v0_000_interloctr"] == "genea_02"
    sessions = {}
    for p in ("train", "val", "test"):
        for c in getattr(split, p):
            sessions.setdefault(c.clip.meta["session"], set()).add(p)
    assert all(len(v) == 1 for v in sessions.values()), sessions
    roles = {c.clip.meta["role"] for c in split.train}
    assert roles == {"main-agent", "interloctr"}


def test_genea2022_monadic_layout_and_its_metadata(tmp_path):
    trees.write_genea2022(tmp_path)
    ds = detect_dataset(tmp_path)
    assert ds.info.key == "genea2022"
    split = read_dataset_split(ds, fps=30.0)
    assert _takes(split, "train") == {"trn_2022_v1_000", "trn_2022_v1_001"}
    assert _takes(split, "val") == {"val_2022_v1_000", "val_2022_v1_001"}
    assert "finger capture" in _skipped(split)["trn_2022_v1_002.bvh"]
    assert {c.group for c in split.val} == {"genea_1", "genea_2"}


def test_genea_truncated_bvh_is_skipped_with_file_and_line(tmp_path):
    trees.write_genea2023(tmp_path)
    f = tmp_path / "val" / "main-agent" / "bvh" / "val_2023_v0_000_main-agent.bvh"
    lines = f.read_text().splitlines()
    f.write_text("\n".join(lines[:-30]) + "\n")
    split = read_dataset_split(detect_dataset(tmp_path), fps=30.0)
    reason = _skipped(split)[f.name]
    assert reason.startswith(f"{f}:") and "frame" in reason.lower()
    assert _takes(split, "val") == {"val_2023_v0_000_interloctr"}


def test_genea_missing_metadata_is_named(tmp_path, capsys):
    trees.write_genea2023(tmp_path)
    (tmp_path / "val" / "metadata.csv").unlink()
    ds = detect_dataset(tmp_path)
    assert any(n.startswith(f"{tmp_path / 'val' / 'metadata.csv'}: not found") for n in ds.notes)
    assert {t.speaker for t in ds.takes if t.part == "val"} == {"genea_val_2023_v0_000_main-agent",
                                                                  "genea_val_2023_v0_000_interloctr"}


# -------------------------------------------------------------------------------------------- AMASS


def test_amass_subsets_with_hands_subjects_held_out_rates_resampled(tmp_path, capsys):
    trees.write_amass(tmp_path / "amass")
    ds = detect_dataset(tmp_path / "amass")
    assert ds.info.key == "amass"
    assert "TCDHands/subject01" in ds.speakers() and "GRAB/s1" in ds.speakers()
    assert not any(t.path.name in ("shape.npz", "neutral_stagei.npz") for t in ds.takes)
    split = read_dataset_split(ds, fps=30.0, seed=0)
    assert "no finger motion" in _skipped(split)["01_01_poses.npz"]
    parts = {c.group: p for p in ("train", "val") for c in getattr(split, p)}
    assert set(parts.values()) == {"train", "val"}
    for p in ("train", "val"):
        for c in getattr(split, p):
            assert parts[c.group] == p  # a subject is on one side only
    tcd = next(c.clip for c in split.train + split.val if c.name.endswith("take0_poses.npz"))
    assert tcd.fps == 30.0 and tcd.meta["resampled_from_fps"] == 120.0 and tcd.n_frames == 150
    grab = next(c.clip for c in split.train + split.val if c.name.endswith("object0_lift_stageii.npz"))
    assert grab.meta["resampled_from_fps"] == 60.0 and grab.n_frames == 150
    # the arms survive the SMPL+H layout and the 4x resampling
    src = trees.synth_clips(4, 2, 5.0, seed=5)[0][0]
    if tcd.meta["speaker"] == "TCDHands/subject01":
        assert np.allclose(tcd.arms, src.arms, atol=1e-4)


def test_amass_one_subset_as_root(tmp_path):
    trees.write_amass(tmp_path / "amass")
    ds = detect_dataset(tmp_path / "amass" / "GRAB")
    assert ds.info.key == "amass" and ds.speakers() == ["GRAB/s1", "GRAB/s2"]


# ---------------------------------------------------------------------------------------- Body2Hands


def test_body2hands_root_is_split_as_before_and_carries_its_licence(tmp_path):
    trees.write_body2hands(tmp_path)
    ds = detect_dataset(tmp_path / "video_data")
    assert ds.info.key == "body2hands"
    got = split_from_datasets([ds], fps=30.0, test_speakers=["seth"], seed=2)
    clips = collect_clips([tmp_path / "video_data"])
    ref = split_clips(clips, test_groups=["seth"], seed=2)
    for p in ("train", "val", "test"):
        assert [c.name for c in getattr(got, p)] == [c.name for c in getattr(ref, p)]
    assert got.sources[0]["licence"].startswith("CC BY-NC 4.0") and got.sources[0]["parts"]["test"]["speakers"] == [
        "seth"]


def test_body2hands_speaker_folders_given_one_by_one_are_split_together_as_before(tmp_path):
    trees.write_body2hands(tmp_path)
    folders = sorted((tmp_path / "video_data").glob("*/train"))
    got = split_from_datasets([detect_dataset(f) for f in folders], fps=30.0, seed=4)
    ref = split_clips(collect_clips(folders), seed=4)
    for p in ("train", "val", "test"):
        assert [c.name for c in getattr(got, p)] == [c.name for c in getattr(ref, p)]
    assert got.val and len(got.sources) == 1


# ------------------------------------------------------------------------------------- general rules


def test_test_speakers_must_exist_and_are_taken_out_of_the_official_split(tmp_path):
    trees.write_beat2(tmp_path)
    ds = detect_dataset(tmp_path)
    with pytest.raises(ValueError, match=r"test speakers \['nobody'\] are not in .*its speakers: \['lawrence'"):
        split_takes(ds, test_speakers=["nobody"])
    parts, how = split_takes(ds, test_speakers=["wayne"])
    assert {t.speaker for t in parts["test"]} >= {"wayne"}
    assert all(t.speaker != "wayne" for t in parts["train"] + parts["val"])
    assert "sessions of ['wayne'] held out into test" in how
    parts, how = split_takes(ds, val_speakers=["scott"])
    assert {t.name for t in parts["val"] if t.speaker == "scott"} == {"2_scott_0_1_1", "2_scott_0_2_2"}
    assert all(t.speaker != "scott" for t in parts["train"]) and "moved to val" in how


def test_a_held_out_speaker_takes_whole_sessions_with_it(tmp_path):
    """GENEA: holding out one person moves their sessions, the other person's takes of them included."""
    trees.write_genea2023(tmp_path)
    ds = detect_dataset(tmp_path)
    parts, how = split_takes(ds, test_speakers=["genea_04"])
    test = {t.name for t in parts["test"]}
    assert {"trn_2023_v0_002_main-agent", "trn_2023_v0_002_interloctr", "val_2023_v0_000_main-agent",
            "val_2023_v0_000_interloctr"} <= test
    sessions = {}
    for p, ts in parts.items():
        for t in ts:
            sessions.setdefault(t.session, set()).add(p)
    assert all(len(v) == 1 for v in sessions.values())


def test_mixed_dataset_and_clip_paths_are_refused(tmp_path, gesture_clip):
    trees.write_beat2(tmp_path / "beat")
    from b2h_robot.train.data_sources import detect_datasets

    with pytest.raises(ValueError, match="mixes dataset folders with other paths"):
        detect_datasets([tmp_path / "beat", gesture_clip])
    assert detect_datasets([gesture_clip]) is None


def test_licence_lines_and_notice():
    rec = {"dataset": "zeggs", "licence": "CC BY-NC-ND 4.0 (ZeroEGGS License.md: non-commercial)",
           "non_commercial": True}
    data = {"datasets": [rec]}
    assert licence_lines(data) == ["zeggs: CC BY-NC-ND 4.0 (ZeroEGGS License.md: non-commercial)"]
    assert "non-commercial purposes only" in non_commercial_notice(data) and "zeggs (CC BY-NC-ND 4.0)" in \
        non_commercial_notice(data)
    tuned = {"train": {"sources": ["b2h-robot synth"]}, "init_from": {"source_data": data}}
    assert licence_lines(tuned) == licence_lines(data) and non_commercial_notice(tuned)  # inherited by fine-tuning
    plain = {"train": {"sources": ["b2h-robot synth"]}}
    assert licence_lines(plain) == ["training data b2h-robot synth: no dataset licence recorded (clips given as files)"]
    assert non_commercial_notice(plain) is None


def test_convert_cli_writes_the_dataset_as_clips_by_part_and_speaker(tmp_path, capsys):
    trees.write_beat2(tmp_path / "beat")
    motion = tmp_path / "beat" / "smplxflame_30"
    (motion / "3_solomon_0_2_2.npz").write_bytes(b"not a zip")
    rc = main(["convert", str(tmp_path / "beat"), "--out", str(tmp_path / "clips"), "--quiet"])
    assert rc == 0
    got = sorted(str(p.relative_to(tmp_path / "clips")) for p in (tmp_path / "clips").rglob("*.npz"))
    assert "train/wayne/1_wayne_0_1_1.npz" in got and "test/scott/2_scott_0_3_3.npz" in got
    assert not any("3_solomon_0_2_2" in g for g in got) and len(got) == 10
    clip = load_clip(tmp_path / "clips" / "val" / "lawrence" / "4_lawrence_0_2_2.npz")
    assert clip.meta["split_part"] == "val" and clip.meta["dataset"] == "beat2" and "BY-NC" in clip.meta["licence"]
    rec = json.loads((tmp_path / "clips" / "split.json").read_text())["datasets"][0]
    assert rec["skipped"][0]["file"] == str(motion / "3_solomon_0_2_2.npz")
    assert f"skipped {motion / '3_solomon_0_2_2.npz'}" in capsys.readouterr().err


def test_eval_reads_a_dataset_root_given_twice_once(tmp_path, capsys):
    """eval's dataset roots do not read through collect_clips: a root given twice is dropped before the split, with
    the same note, and the report is the one of the root given once."""
    root = tmp_path / "beat_english_v2.0.0"
    trees.write_beat2(root)
    args = ["eval", "--json", "--lookahead", "off", "--data", str(root)]
    assert main(args) == 0
    once = json.loads(capsys.readouterr().out)
    assert main([*args, str(root)]) == 0
    cap = capsys.readouterr()
    assert f"note: --data names the same data more than once; read once, dropped: {root} (given twice)" in cap.err
    twice = json.loads(cap.out)
    assert twice["clips"] == once["clips"] and len(once["clips"]) == 3


def test_amass_root_is_listed_once_and_the_listing_passed_to_the_scan(tmp_path):
    """find_root lists the subjects and their files; scan reads that listing instead of listing the folders again
    (a take added after the listing is not in it), and a plain folder still scans as before."""
    from b2h_robot.formats.datasets import amass

    trees.write_amass(tmp_path / "amass")
    for root, speakers in ((tmp_path / "amass", 5), (tmp_path / "amass" / "GRAB", 2)):
        listing = amass.find_root(root)
        assert isinstance(listing, amass.Listing) and listing.root == root
        before = amass.scan(root)
        assert len(before.speakers()) == speakers
        late = sorted(root.rglob("*_stageii.npz"))[0]
        extra = late.with_name("late_stageii.npz")
        extra.write_bytes(late.read_bytes())
        ds = amass.scan(listing)
        assert [t.name for t in ds.takes] == [t.name for t in before.takes] and ds.root == root
        assert extra in [t.path for t in amass.scan(root).takes]  # a fresh scan of the folder lists it
        extra.unlink()
    assert detect_dataset(tmp_path / "amass").takes == amass.scan(tmp_path / "amass").takes
