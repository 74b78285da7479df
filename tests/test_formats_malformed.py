"""Malformed motion files built in tmp_path: each is refused with one message naming the file and the key, field or
line, through the library (ClipFormatError) and every command that reads motion (convert, show, run --source replay:,
eval --data / --train-data), never with numpy's or a codec's words and never with a traceback."""

from __future__ import annotations

import pickle
import re

import dataset_trees as trees
import numpy as np
import pytest

from b2h_robot.cli.main import main
from b2h_robot.evaluate.dataset import collect_clips
from b2h_robot.formats.bvh import read_bvh
from b2h_robot.formats.clip import FPS_RANGE, Clip, ClipFormatError, check_fps, fps_problem, load_clip, save_clip
from b2h_robot.formats.datasets import read_csv_rows
from b2h_robot.formats.files import read_text_file
from b2h_robot.formats.joint_maps import load_joint_map
from b2h_robot.formats.reader import read_motion
from b2h_robot.formats.smplx import read_smpl_npz

SMALL_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Arm
  {
    OFFSET 10 0 0
    CHANNELS 1 Zrotation
    End Site
    {
      OFFSET 25 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
1 2 3 10 20 30 5
0 0 0 0 0 0 -45
"""
NUMPY_WORDS = ("allow_pickle", "unsafely", "pickle.load", "could not convert", "codec can't decode")


def _arms(n: int = 10) -> np.ndarray:
    return np.zeros((n, 6, 3), np.float32)


def _cli(argv: list[str], capsys) -> tuple[int, str]:
    rc = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    for words in NUMPY_WORDS:
        assert words not in err, err
    return rc, err


def _every_command(path, capsys, tmp_path) -> list[tuple[str, int, str]]:
    """(command, exit status, stderr) of convert, show, run --source replay:, eval --data and --train-data on path."""
    good = save_clip(Clip(fps=30.0, arms=_arms(80), hands=np.zeros((80, 2, 16, 3))), tmp_path / "good_clip.npz")
    calls = {
        "convert": ["convert", str(path), "--out", str(tmp_path / "out_conv.npz")],
        "show": ["show", str(path), "--out", str(tmp_path / "out.png")],
        "run": ["run", "--source", f"replay:{path}?speed=0", "--sink", f"record:{tmp_path / 'out_rec.npz'}",
                "--log-level", "error"],
        "eval": ["eval", "--data", str(path), "--lookahead", "off"],
        "eval --train-data": ["eval", "--data", str(good), "--train-data", str(path), "--lookahead", "off"],
    }  # fmt: skip
    out = []
    for name, argv in calls.items():
        rc, err = _cli(argv, capsys)
        out.append((name, rc, err))
    assert not (tmp_path / "out_conv.npz").exists() and not (tmp_path / "out_rec.npz").exists()
    return out


def _assert_refused_everywhere(path, words, capsys, tmp_path):
    for name, rc, err in _every_command(path, capsys, tmp_path):
        # convert reports a bad input among its files as a failed file (exit 1); show, run and eval as a user
        # error (exit 2)
        assert rc == (1 if name == "convert" else 2), (name, rc, err)
        assert f"{path}: {words}" in err, (name, err)
        if rc == 2:
            assert f"b2h-robot {name.split()[0]}: {path}: {words}" in err, (name, err)


# ------------------------------------------------------------------------------------------ 1. not an .npz at all
def test_a_text_file_named_npz_is_not_an_npz_archive_everywhere(tmp_path, capsys):
    p = tmp_path / "c_text.npz"
    p.write_text("fps,arms\n30,0 0 0\n")
    with pytest.raises(ClipFormatError, match=r"c_text\.npz: not an \.npz archive \(a zip of \.npy arrays\); it is a "
                       r"text file$"):  # fmt: skip
        load_clip(p)
    with pytest.raises(ClipFormatError, match=r"c_text\.npz: not an \.npz archive"):
        read_motion(p)
    with pytest.raises(ClipFormatError, match=r"c_text\.npz: not an \.npz archive"):
        read_smpl_npz(p)
    with pytest.raises(ClipFormatError, match=r"c_text\.npz: not an \.npz archive"):
        collect_clips([p])
    _assert_refused_everywhere(p, "not an .npz archive (a zip of .npy arrays)", capsys, tmp_path)


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b"", "an empty file, not an .npz archive"),
        (pickle.dumps({"fps": 30.0}), "a Python pickle, not an .npz archive (a zip of .npy arrays); pickles are never"),
        ("fps 30".encode("utf-16"), "not an .npz archive (a zip of .npy arrays); it is a UTF-16 text file"),
        (b"\x00\x01\x02\xff\xfe\x80" * 50, "not an .npz archive (a zip of .npy arrays); it is a binary file"),
    ],
)
def test_other_non_npz_files_say_what_they_are(tmp_path, content, words):
    p = tmp_path / "bad.npz"
    p.write_bytes(content)
    with pytest.raises(ClipFormatError) as e:
        read_motion(p)
    assert str(e.value) == f"{p}: {words}" or str(e.value).startswith(f"{p}: {words}"), str(e.value)
    assert "allow_pickle" not in str(e.value) and "unsafely" not in str(e.value)


def test_a_single_npy_array_named_npz_and_a_text_file_named_npy(tmp_path):
    p = tmp_path / "arr.npz"
    with open(p, "wb") as f:
        np.save(f, np.zeros(3))
    with pytest.raises(ClipFormatError, match=r"arr\.npz: a single \.npy array, not an \.npz archive"):
        read_motion(p)
    d = tmp_path / "take"
    d.mkdir()
    (d / "full_bodies2.npy").write_text("not an array\n")
    np.save(d / "full_hands2.npy", np.zeros((1, 64, 252)))
    with pytest.raises(ClipFormatError, match=r"full_bodies2\.npy: not an \.npy array file; it is a text file") as e:
        read_motion(d)
    assert "allow_pickle" not in str(e.value)
    q = tmp_path / "other.npy"
    q.write_text("1 2 3\n")
    with pytest.raises(ClipFormatError, match=r"other\.npy: not an \.npy array file; it is a text file"):
        read_motion(q)


def test_a_truncated_npz_is_still_not_a_readable_npz(tmp_path):
    good = save_clip(Clip(fps=30.0, arms=np.random.default_rng(0).normal(size=(200, 6, 3))), tmp_path / "g.npz")
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:300])  # starts as a zip, ends early
    with pytest.raises(ClipFormatError, match=r"cut\.npz: not a readable \.npz"):
        read_motion(cut)


# ------------------------------------------------------------------------------------------ 2. fps not a number
def test_fps_that_is_a_string_names_the_file_and_key(tmp_path, capsys):
    p = tmp_path / "fps_str.npz"
    np.savez(p, fps=np.array("thirty"), arms=_arms())
    msg = f"{p}: key 'fps' must be a number, got 'thirty'"
    with pytest.raises(ClipFormatError) as e:
        load_clip(p)
    assert str(e.value) == msg
    with pytest.raises(ClipFormatError, match="key 'fps' must be a number, got 'thirty'"):
        read_motion(p)
    _assert_refused_everywhere(p, "key 'fps' must be a number, got 'thirty'", capsys, tmp_path)
    s = tmp_path / "smpl.npz"
    np.savez(s, poses=np.zeros((5, 165)), mocap_framerate=np.array("thirty"))
    with pytest.raises(ClipFormatError) as e:
        read_motion(s)
    assert str(e.value) == f"{s}: key 'mocap_framerate' must be a number, got 'thirty'"
    b = tmp_path / "fps_bool.npz"
    np.savez(b, fps=np.array(True), arms=_arms())
    with pytest.raises(ClipFormatError, match="key 'fps' must be a number, got True"):
        load_clip(b)


# ------------------------------------------------------------------------------------------ 3. implausible fps
@pytest.mark.parametrize("fps", [1e300, 5000.0, 0.5, 1e-300])
def test_a_clip_fps_outside_the_plausible_range_is_refused(tmp_path, fps):
    p = tmp_path / "f.npz"
    np.savez(p, fps=np.float64(fps), arms=_arms())
    with pytest.raises(ClipFormatError) as e:
        load_clip(p)
    assert str(e.value) == f"{p}: key 'fps' must be a plausible frame rate, 1 to 1000 fps, got {fps:g}"
    s = tmp_path / "smpl.npz"
    np.savez(s, poses=np.zeros((5, 165)), mocap_frame_rate=np.float64(fps))
    with pytest.raises(ClipFormatError, match=r"smpl\.npz: key 'mocap_frame_rate' must be a plausible frame rate.*"
                       + re.escape(f"got {fps:g}") + "$"):  # fmt: skip
        read_motion(s)
    with pytest.raises(ClipFormatError, match="must be a plausible frame rate"):
        Clip(fps=fps, arms=_arms())
    with pytest.raises(ClipFormatError, match=r"out\.npz: key 'fps' must be a plausible frame rate"):
        c = Clip(fps=30.0, arms=_arms())
        c.fps = fps
        save_clip(c, tmp_path / "out.npz")


def test_the_ends_of_the_fps_range_are_accepted(tmp_path):
    assert FPS_RANGE == (1.0, 1000.0)
    for fps in FPS_RANGE:
        p = save_clip(Clip(fps=fps, arms=_arms()), tmp_path / f"c{fps:g}.npz")
        assert load_clip(p).fps == fps
    for ft, fps in (("1", 1.0), ("0.001", 1000.0), ("0.0083333", 120.0)):
        p = tmp_path / "ok.bvh"
        p.write_text(SMALL_BVH.replace("Frame Time: 0.04", f"Frame Time: {ft}"))
        assert read_bvh(p).fps == fps


def test_one_rule_words_every_frame_rate_check(tmp_path, capsys):
    assert fps_problem(1) is None and fps_problem(30.0) is None and fps_problem(np.float64(1000.0)) is None
    for bad in (0, -30, 0.5, 1000.5, float("nan"), float("inf")):
        assert fps_problem(bad) == f"must be a plausible frame rate, 1 to 1000 fps, got {bad:g}"
    assert fps_problem(10**400).endswith(f"got {10**400}")  # an int too large for a float is shown, not an error
    assert fps_problem("30") == "must be a number, got '30'" and fps_problem(True) == "must be a number, got True"
    # a file's field and the options say the same rule, each naming its own field or option
    rule = fps_problem(5000.0)
    p = tmp_path / "f.npz"
    np.savez(p, fps=np.float64(5000.0), arms=_arms())
    with pytest.raises(ClipFormatError) as e:
        load_clip(p)
    assert str(e.value) == f"{p}: key 'fps' {rule}"
    with pytest.raises(ValueError) as e:
        check_fps(5000.0, "--fps", "value")  # an option's value (import-official --fps)
    assert str(e.value) == f"--fps: value {rule}"
    good = save_clip(Clip(fps=30.0, arms=_arms()), tmp_path / "good.npz")
    rc, err = _cli(["convert", str(good), "--out", str(tmp_path / "x.npz"), "--fps", "5000"], capsys)
    assert rc == 2 and f"b2h-robot convert: --fps {rule}" in err


def test_an_npz_at_1e300_fps_is_refused_by_convert_and_run(tmp_path, capsys):
    p = tmp_path / "fast.npz"
    np.savez(p, fps=np.float64(1e300), arms=_arms(80), hands=np.zeros((80, 2, 16, 3)))
    _assert_refused_everywhere(p, "key 'fps' must be a plausible frame rate, 1 to 1000 fps, got 1e+300", capsys,
                               tmp_path)  # fmt: skip


@pytest.mark.parametrize(("ft", "fps"), [("1e-300", "1e+300"), ("1e300", "1e-300"), ("0.0001", "10000"), ("2", "0.5")])
def test_a_bvh_frame_time_outside_the_range_names_file_line_field_and_value(tmp_path, capsys, ft, fps):
    p = tmp_path / "take.bvh"
    p.write_text(SMALL_BVH.replace("Frame Time: 0.04", f"Frame Time: {ft}"))
    with pytest.raises(ClipFormatError) as e:
        read_bvh(p)
    msg = (f"{p}:18: bad Frame Time: {ft} s; 1 / Frame Time must be a plausible frame rate, 1 to 1000 fps, got {fps} "
           "(Frame Time 0.001 to 1 s)")
    assert str(e.value) == msg
    rc, err = _cli(["convert", str(p), "--out", str(tmp_path / "o.npz")], capsys)
    assert rc == 1 and f"b2h-robot convert: {msg}" in err
    assert not (tmp_path / "o.npz").exists()


# ------------------------------------------------------------------------------------------ 5. a folder, no motion
def test_a_folder_with_no_motion_file_says_what_is_accepted(tmp_path, capsys):
    d = tmp_path / "notes"
    d.mkdir()
    (d / "readme.txt").write_text("hello")
    with pytest.raises(ClipFormatError) as e:
        read_motion(d)
    msg = str(e.value)
    assert msg.startswith(f"{d}: a folder with no motion file; expected a Body2Hands take folder holding "
                          "full_bodies2.npy and full_hands2.npy, or give one motion file (.bvh, .npz, .npy, .mcap)")
    assert "full_bodies2.npy: file not found" not in msg
    rc, err = _cli(["show", str(d), "--out", str(tmp_path / "o.png")], capsys)
    assert rc == 2 and f"b2h-robot show: {d}: a folder with no motion file" in err
    rc, err = _cli(["run", "--source", f"replay:{d}?speed=0", "--sink", f"record:{tmp_path / 'r.npz'}",
                    "--log-level", "error"], capsys)  # fmt: skip
    assert rc == 2 and f"b2h-robot run: {d}: a folder with no motion file" in err
    assert err.count("\n") <= 2  # the line and the traceback hint


def test_a_folder_of_motion_files_or_of_takes_says_give_one(tmp_path, capsys):
    d = tmp_path / "mocap"
    d.mkdir()
    (d / "a.bvh").write_text(SMALL_BVH)
    save_clip(Clip(fps=30.0, arms=_arms()), d / "b.npz")
    with pytest.raises(ClipFormatError, match=r"mocap: a folder, not one motion file; it holds 2 motion file\(s\) "
                       r"\(a\.bvh, b\.npz\): give one of them"):  # fmt: skip
        read_motion(d)
    root = tmp_path / "video_data"
    take = root / "spk" / "train"
    take.mkdir(parents=True)
    np.save(take / "full_bodies2.npy", np.zeros((1, 64, 36)))
    with pytest.raises(ClipFormatError, match=r"video_data: a folder of 1 Body2Hands takes, not one take; give one"):
        read_motion(root)
    # the message only lists the takes: a bad one beside a good one is named, not checked, and nothing is printed
    trees.write_body2hands(tmp_path / "both", speakers=("good",))
    both = tmp_path / "both" / "video_data"
    (both / "bad" / "train").mkdir(parents=True)
    (both / "bad" / "train" / "full_bodies2.npy").write_bytes(b"")
    capsys.readouterr()
    with pytest.raises(ClipFormatError) as e:
        read_motion(both)
    assert str(e.value) == (f"{both}: a folder of 2 Body2Hands takes, not one take; give one of them "
                            f"({both / 'bad' / 'train'}, {both / 'good' / 'train'})")
    assert capsys.readouterr().err == ""
    with pytest.raises(ClipFormatError, match=r"full_hands2\.npy: file not found \(a Body2Hands take folder holds "
                       r"full_bodies2\.npy and full_hands2\.npy\)"):  # fmt: skip
        read_motion(take)


# ------------------------------------------------------------------------------------------ 6. UTF-16 / binary BVH
@pytest.mark.parametrize(
    ("encode", "words"),
    [
        (lambda t: t.encode("utf-16"), "a UTF-16 text file (byte-order mark FF FE), not BVH text"),
        (lambda t: t.encode("utf-16-be"), "a UTF-16 text file (every other byte NUL, no byte-order mark), not BVH"),
        (lambda t: t.encode("utf-32"), "a UTF-32 text file (byte-order mark FF FE 00 00), not BVH text"),
        (lambda t: b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + t.encode(), "a binary file (a NUL byte at offset 8), not"),
    ],
)
def test_a_bvh_that_is_not_utf8_text_says_what_it_is(tmp_path, capsys, encode, words):
    p = tmp_path / "take.bvh"
    p.write_bytes(encode(SMALL_BVH))
    with pytest.raises(ClipFormatError) as e:
        read_bvh(p)
    assert str(e.value).startswith(f"{p}: {words}"), str(e.value)
    assert "no MOTION section" not in str(e.value)
    rc, err = _cli(["convert", str(p), "--out", str(tmp_path / "o.npz")], capsys)
    assert rc == 1 and f"b2h-robot convert: {p}: {words}" in err
    rc, err = _cli(["show", str(p), "--out", str(tmp_path / "o.png")], capsys)
    assert rc == 2 and f"b2h-robot show: {p}: {words}" in err


def test_a_utf8_bvh_with_a_byte_order_mark_is_read(tmp_path):
    p = tmp_path / "bom.bvh"
    p.write_bytes(SMALL_BVH.encode("utf-8-sig"))
    m = read_bvh(p)
    assert m.skeleton.names == ["Hips", "Arm"] and m.fps == 25.0


# ------------------------------------------------------------------------------------------ 7. binary text files
@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b"\x93\xff\x00\x12" * 20, "a binary file (a NUL byte at offset 2), not a joint map"),
        ('name = "x"\n'.encode("utf-16"), "a UTF-16 text file (byte-order mark FF FE), not a joint map"),
        (b'name = "\x93rig\x94"\n', "not UTF-8 text (byte 0x93 at offset 8), so not a joint map"),
    ],
)
def test_a_joint_map_that_is_not_utf8_text_names_the_file(tmp_path, capsys, content, words):
    m = tmp_path / "map.toml"
    m.write_bytes(content)
    with pytest.raises(ClipFormatError) as e:
        load_joint_map(m)
    assert str(e.value).startswith(f"{m}: {words}"), str(e.value)
    bvh = tmp_path / "t.bvh"
    bvh.write_text(SMALL_BVH)
    rc, err = _cli(["convert", str(bvh), "--joint-map", str(m), "--out", str(tmp_path / "o.npz")], capsys)
    assert rc == 2 and f"b2h-robot convert: {m}: {words}" in err


def test_a_dataset_csv_that_is_not_utf8_names_the_file(tmp_path):
    c = tmp_path / "info.csv"
    c.write_bytes("a,b\n1,2\n".encode("utf-16"))
    with pytest.raises(ClipFormatError, match=r"info\.csv: a UTF-16 text file \(byte-order mark FF FE\), not a CSV"):
        read_csv_rows(c)
    c.write_bytes(b"a,b\n\x93x,2\n")
    with pytest.raises(ClipFormatError, match=r"info\.csv: not UTF-8 text \(byte 0x93 at offset 4\)"):
        read_csv_rows(c)
    c.write_bytes("\ufeffa,b\n1,2\n".encode())  # a UTF-8 byte-order mark is fine
    assert read_csv_rows(c) == [["a", "b"], ["1", "2"]]
    with pytest.raises(ClipFormatError, match=r"missing\.txt: file not found"):
        read_text_file(tmp_path / "missing.txt", "a joint map")
