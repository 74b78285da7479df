"""A user's mistake is one line and an exit code, never a traceback; what a run writes is checked before the run
(a recording, the metrics, a calibration), and a recording that still cannot be saved fails the run."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from b2h_robot.cli.main import TRACEBACK_ENV, main
from b2h_robot.common.paths import check_output_path
from b2h_robot.formats.clip import Clip, save_clip


def _clip(tmp_path):
    t = np.arange(60) / 30.0
    arms = np.zeros((60, 6, 3))
    arms[:, 2, 2] = -1.0 + 0.3 * np.sin(t)
    return save_clip(Clip(fps=30.0, arms=arms, hands=np.zeros((60, 2, 16, 3))), tmp_path / "in.npz")


def _run(tmp_path, *extra: str) -> int:
    return main(["run", "--source", f"replay:{_clip(tmp_path)}?speed=0", "--duration", "1", "--log-level", "error",
                 *extra])  # fmt: skip


def test_output_paths_are_checked_before_the_run(tmp_path, capsys):
    (tmp_path / "folder.npz").mkdir()
    cases = [
        (["--sink", f"record:{tmp_path / 'folder.npz'}"], "is a folder"),
        (["--sink", f"record:{tmp_path / 'out.txt'}"], "ends in .npz (a clip) or .mcap"),
        (["--sink", f"record:{tmp_path / 'in.npz' / 'x.npz'}"], "cannot create the folder"),  # a file as folder
        (["--sink", f"record:{tmp_path / 'ok.npz'}", "--metrics-out", str(tmp_path / "folder.npz")], "--metrics-out"),
        (["--sink", f"record:{tmp_path / 'ok.npz'}", "--profile", str(tmp_path / "folder.npz")], "--profile"),
    ]
    for extra, words in cases:
        assert _run(tmp_path, *extra) == 2, extra
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err, (extra, err)
    assert not (tmp_path / "ok.npz").exists()  # refused before any frame was made
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder.npz", "in.npz"]  # no probe or temporary file


def test_check_output_path_makes_the_folder_and_leaves_nothing(tmp_path):
    p = check_output_path(tmp_path / "a" / "b" / "rec.npz", "record:x")
    assert p.parent.is_dir() and list(p.parent.iterdir()) == []
    # a folder where no file can be made, even by root (permission bits would not stop root): Linux's /proc
    with pytest.raises(ValueError, match=r"record:x: cannot write in /proc"):
        check_output_path("/proc/b2h-rec.npz", "record:x")


def test_output_file_removes_the_folders_it_made_when_what_follows_fails(tmp_path, monkeypatch):
    """common.paths.output_file (import-official --out): the file's folders are made; a failed body (Ctrl+C too)
    or a failed check removes again those it made that are still empty; folders that were there, or hold a file,
    stay."""
    from b2h_robot.common.paths import CreatedFolders, output_file

    target = tmp_path / "new" / "deep" / "x.onnx"
    for error in (RuntimeError("later failure"), KeyboardInterrupt()):
        with pytest.raises(type(error)), output_file(target) as p:
            assert p == target and p.parent.is_dir() and not p.exists()
            raise error
        assert not (tmp_path / "new").exists()
    with pytest.raises(RuntimeError), output_file(target) as p:  # what the body wrote keeps its folders
        (p.parent / "partial.txt").write_text("x")
        raise RuntimeError("later failure")
    assert (target.parent / "partial.txt").is_file()
    (target.parent / "partial.txt").unlink()
    with pytest.raises(RuntimeError), output_file(target):  # the folders were there before: they stay
        raise RuntimeError("later failure")
    assert target.parent.is_dir()
    with output_file(tmp_path / "ok" / "y.onnx") as p:  # a body that succeeds keeps its folder and file
        p.write_bytes(b"model")
    assert p.read_bytes() == b"model"
    with pytest.raises(ValueError, match=r"^--out: .* is a folder"), output_file(tmp_path / "ok"):
        pass

    real_open = Path.open

    def no_probe(self, *a, **k):  # a folder where no file can be made (a read-only file system), even by root
        if self.name.endswith(".probe"):
            raise OSError(30, "Read-only file system")
        return real_open(self, *a, **k)

    monkeypatch.setattr(Path, "open", no_probe)
    with pytest.raises(ValueError, match="--export: cannot write in"), output_file(tmp_path / "ro" / "z", "--export"):
        pass
    monkeypatch.undo()
    assert not (tmp_path / "ro").exists()  # made by the check, removed when it refused the path
    made = CreatedFolders()  # the same for folders made one by one (b2h-robot train's --out and --export)
    with pytest.raises(RuntimeError), made.removed_on_failure():
        made.mkdir(tmp_path / "run" / "a", "--out", tmp_path / "run" / "a")
        made.check_output_path(tmp_path / "exp" / "m.onnx", "--export")
        raise RuntimeError("later failure")
    assert sorted(q.name for q in tmp_path.iterdir()) == ["new", "ok"]


def test_a_recording_that_cannot_be_saved_fails_the_run(tmp_path, monkeypatch):
    """A sink whose close() fails (disk full, the folder removed during the run): exit 1, metrics name it."""
    import b2h_robot.sinks.record as record

    def full_disk(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(record, "save_clip", full_disk)
    metrics = tmp_path / "m.json"
    assert _run(tmp_path, "--sink", f"record:{tmp_path / 'rec.npz'}", "--metrics-out", str(metrics)) == 1
    m = json.loads(metrics.read_text())
    assert m["failed"].startswith(f"sink record:{tmp_path / 'rec.npz'} close:") and "No space left" in m["failed"]


def test_save_clip_leaves_no_temporary_file_when_it_fails(tmp_path):
    (tmp_path / "taken.npz").mkdir()  # replace() onto a folder fails after the temporary file was written
    with pytest.raises(OSError):
        save_clip(Clip(fps=30.0, arms=np.zeros((5, 6, 3))), tmp_path / "taken.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.npz"]


def test_vmc_calibration_out_is_checked_when_the_source_opens(tmp_path):
    from b2h_robot.sources.registry import make_source

    (tmp_path / "calib.json").mkdir()
    src = make_source(f"vmc://127.0.0.1:0?calibration_out={tmp_path / 'calib.json'}")
    with pytest.raises(ValueError, match="calibration_out: .* is a folder"):
        src.open()
    src.close()


def test_bad_files_and_values_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"not a model")
    calls = [
        (["info", "--model", str(garbage)], "not a loadable ONNX model"),
        (["eval", "--data", str(tmp_path / "nope.npz"), "--lookahead", "off"], "no such file or folder"),
        (["eval", "--data", str(tmp_path / "nope.npz"), "--nn-segment", "0"], "--nn-segment must be"),
        (["export", str(tmp_path / "nope.pt"), "--out", str(tmp_path / "x.onnx")], "not found"),
        (["hw", "ping", "--port", "/dev/ttyNOPE", "--hand", "no_such_hand"], "unknown hand profile 'no_such_hand'"),
        (["hw", "ping", "--port", "/dev/ttyNOPE"], "give --protocol"),
        (["hw", "ping", "--port", "/dev/ttyNOPE", "--protocol", "dynamixel", "--id", "300"], "0..252, got [300]"),
        (["hw", "set-id", "--port", "/dev/ttyNOPE", "--protocol", "feetech-sts", "--id", "1", "--new-id", "254"],
         "--new-id must be a servo ID in 0..252, got 254"),
        (["hw", "ping", "--port", "/dev/ttyNOPE", "--protocol", "feetech-sts", "--hand", "leap_right"],
         "does not match"),
        (["hw", "emulate", "--protocol", "dynamixel", "--seconds", "0"], "--seconds must be > 0"),
        (["demo", "--no-sim", "--out", str(tmp_path / "d"), "--rate", "0"], "--rate must be a number of Hz"),
        (["run", "--source", "replay:nope_plan.npz", "--duration", "1"],
         f"replay:nope_plan.npz: no such file nope_plan.npz (a relative path is read from the folder the node runs "
         f"in, {Path.cwd()})"),
    ]
    for argv, words in calls:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err, (argv, err)
        assert f"\nb2h-robot {argv[0]}: " in "\n" + err, err  # (eval prints the model's licence line first)
    monkeypatch.setenv(TRACEBACK_ENV, "1")  # for a bug report: the traceback back
    with pytest.raises(Exception, match="INVALID_PROTOBUF"):
        main(["info", "--model", str(garbage)])


@pytest.mark.parametrize("blank", ["", "  "])
def test_an_output_path_that_names_nothing_is_refused_naming_the_option(tmp_path, monkeypatch, capsys, blank):
    """An empty or blank output path would write into the current folder: every command refuses it, exit 2."""
    clip = str(_clip(tmp_path))
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    source = ["--source", f"replay:{clip}?speed=0", "--duration", "1", "--log-level", "error"]
    checked_when_run = [  # b2h_robot.common.paths.check_named_path: "b2h-robot X: OPTION 'TEXT': no ... named"
        (["synth", "--minutes", "0.05", "--quiet", "--out", blank], "--out", "folder"),
        (["demo", "--seconds", "1", "--no-sim", "--out", blank], "--out", "folder"),
        (["show", clip, "--out", blank], "--out", "file"),
        (["convert", clip, "--out", blank], "--out", "file or folder"),
        (["run", *source, "--metrics-out", blank], "--metrics-out", "file"),
        (["run", *source, "--profile", blank], "--profile", "file"),
        (["hw", "calibrate", "--port", "/dev/ttyNOPE", "--hand", "leap_right", "--out", blank], "--out", "file"),
    ]
    for argv, option, kind in checked_when_run:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith(f"b2h-robot {argv[0]}: {option} {blank!r}: no {kind} named (it would write into the "
                              f"current folder); give the output {kind}"), (argv, err)
    parsed_as_paths = [  # b2h_robot.common.paths.named_path_arg: argparse names the option
        (["train", "--data", clip, "--out", blank], "--out", "folder"),
        (["train", "--data", clip, "--out", str(tmp_path / "run"), "--export", blank], "--export", "file"),
        (["eval", "--data", clip, "--plot", blank], "--plot", "file"),
        (["export", str(tmp_path / "a.pt"), "--out", blank], "--out", "file"),
        (["import-official", "a.pth", "--preprocess", "b.npz", "--out", blank], "--out", "file"),
        (["bench", "--variants-dir", blank], "--variants-dir", "folder"),
    ]
    for argv, option, kind in parsed_as_paths:
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2, argv
        err = capsys.readouterr().err
        assert f"b2h-robot {argv[0]}: error: argument {option}: {blank!r}: no {kind} named" in err, (argv, err)
    assert list(cwd.iterdir()) == [] and not (tmp_path / "run").exists()


def test_the_output_path_checks_refuse_a_path_that_names_nothing(tmp_path):
    import argparse

    from b2h_robot.common.paths import check_named_path, named_path_arg, output_folder

    for blank in ("", " ", "\t"):
        shown = re.escape(repr(blank))
        with pytest.raises(ValueError, match=rf"^--out {shown}: no folder named .*folder \(default: d\)$"):
            check_named_path(blank, "--out", "folder", default="d")
        with pytest.raises(ValueError, match=rf"^record:x {shown}: no file named"):
            check_output_path(blank, "record:x")
        with pytest.raises(ValueError, match=rf"^--out {shown}: no folder named"), output_folder(blank):
            pass
        with pytest.raises(argparse.ArgumentTypeError, match=rf"^{shown}: no file named"):
            named_path_arg("file")(blank)
    check_named_path(" a ", "--out")  # a name with blanks around it is a name
    assert named_path_arg("folder")(str(tmp_path / "x")) == tmp_path / "x" and not (tmp_path / "x").exists()


def test_show_convert_demo_and_synth_refusals_are_raised_and_reported_by_main(tmp_path, capsys, monkeypatch):
    """The commands raise their refusals (ValueError); b2h_robot.cli.main prints them, the same words as before."""
    clip = str(_clip(tmp_path))  # 60 frames at 30 fps
    (tmp_path / "nothing").mkdir()
    png, npz = str(tmp_path / "x.png"), str(tmp_path / "x.npz")
    calls = [
        (["show", clip, "--out", png, "--dpi", "5"], "--dpi must be 10 to 600, got 5"),
        (["show", clip, "--out", png, "--start-s", "5"],
         "--start-s/--end-s: empty time range 5..the end s (the clip is 2.00 s)"),
        (["show", clip, "--out", str(tmp_path / "x.gif")], f"--out {tmp_path / 'x.gif'}: expected a picture file"),
        (["convert", clip, "--out", npz, "--fps", "30"],
         "--fps resamples the takes of a dataset root; a file keeps its own rate"),
        (["convert", str(tmp_path / "nothing"), "--out", npz], "no input files"),
        (["convert", clip, "--out", str(tmp_path / "x.txt")],
         f"--out {tmp_path / 'x.txt'}: convert writes canonical clips (.npz), not .txt files"),
        (["demo", "--out", str(tmp_path / "d"), "--seconds", "0.5"], "--seconds must be in [1, 600], got 0.5"),
        (["synth", "--out", str(tmp_path / "c"), "--minutes", "0.05", "--idle-arms", str(tmp_path / "no_idle")],
         f"--idle-arms: {tmp_path / 'no_idle'}: idle arm recordings not found"),
    ]
    hint = f"  ({TRACEBACK_ENV}=1 shows the traceback)"
    for argv, words in calls:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.splitlines()
        assert err[-2].startswith(f"b2h-robot {argv[0]}: {words}") and err[-1] == hint, (argv, err)
        assert sum(line.startswith("b2h-robot ") for line in err) == 1, err  # printed once, by main
    monkeypatch.setenv(TRACEBACK_ENV, "1")
    for argv, words in calls:  # raised, not printed: with the traceback asked for, the error itself comes out
        with pytest.raises(ValueError) as e:
            main(argv)
        assert str(e.value).startswith(words), (argv, str(e.value))
    assert not (tmp_path / "d").exists() and not (tmp_path / "c").exists() and not Path(npz).exists()


def test_run_eval_and_info_refusals_are_raised_and_reported_by_main(tmp_path, capsys, monkeypatch):
    """run (its config and sinks, --metrics-out, a port refused when the node opens it), eval and info raise their
    refusals; b2h_robot.cli.main prints each once, the same words as before, with its hint line, exit 2."""
    import socket

    clip = str(_clip(tmp_path))
    (tmp_path / "folder.json").mkdir()
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))  # held for the test: the node's bind fails when it opens its source, in node.run
    port = taken.getsockname()[1]
    quiet = ["--sink", f"record:{tmp_path / 'rec.npz'}", "--duration", "1", "--log-level", "error"]
    calls = [
        (["run", "--source", f"replay:{clip}?speed=0&speed=1", *quiet], "replay:", "parameter 'speed' given twice"),
        (["run", "--source", f"replay:{clip}?speed=0", "--metrics-out", str(tmp_path / "folder.json"), *quiet],
         f"--metrics-out: {tmp_path / 'folder.json'} is a folder", None),
        (["run", "--source", f"udp://127.0.0.1:{port}?profile=nao", *quiet], f"cannot bind UDP 127.0.0.1:{port}",
         None),
        (["eval", "--data", clip, "--lookahead", "off", "--threads", "0"], "--threads must be >= 1", None),
        (["eval", "--model", str(tmp_path / "nope.onnx"), "--data", clip], f"generator model {tmp_path / 'nope.onnx'} "
         "not found", None),
        (["info", "--model", str(tmp_path / "nope.onnx")], f"--model {tmp_path / 'nope.onnx'}: no such file", None),
    ]  # fmt: skip
    hint = f"  ({TRACEBACK_ENV}=1 shows the traceback)"
    try:
        for argv, words, more in calls:
            assert main(argv) == 2, argv
            err = capsys.readouterr().err.splitlines()
            assert err[-2].startswith(f"b2h-robot {argv[0]}: {words}") and err[-1] == hint, (argv, err)
            assert more is None or more in err[-2], (argv, err)
            assert sum(line.startswith("b2h-robot ") for line in err) == 1 and err.count(hint) == 1, err  # once
        monkeypatch.setenv(TRACEBACK_ENV, "1")
        for argv, words, _ in calls:  # raised, not printed: with the traceback asked for, the error itself comes out
            with pytest.raises((ValueError, OSError)) as e:
                main(argv)
            assert str(e.value).startswith(words), (argv, str(e.value))
    finally:
        taken.close()


def test_a_user_error_ends_with_the_traceback_hint_the_docs_explain(capsys):
    from pathlib import Path

    assert main(["hw", "ping", "--port", "/dev/ttyNOPE"]) == 2
    err = capsys.readouterr().err.splitlines()
    hint = f"  ({TRACEBACK_ENV}=1 shows the traceback)"
    assert err[-2].startswith("b2h-robot hw: give --protocol") and err[-1] == hint and err.count(hint) == 1, err
    docs = (Path(__file__).resolve().parents[1] / "docs" / "architecture.md").read_text()
    assert f"`{hint}`" in docs and f"with `{TRACEBACK_ENV}=1` in the environment" in docs  # as printed, explained


def test_clip_values_must_be_numbers_that_stay_finite_in_float32(tmp_path, capsys):
    from b2h_robot.formats.clip import ClipFormatError, load_clip

    big = np.zeros((10, 6, 3))
    big[3, 2, 1] = 1e200  # finite in float64, inf once stored as float32
    np.savez(tmp_path / "big.npz", fps=30.0, arms=big)
    with pytest.raises(ClipFormatError, match=r"big.npz: key 'arms' holds non-finite values .*float32"):
        load_clip(tmp_path / "big.npz")
    np.savez(tmp_path / "text.npz", fps=30.0, arms=np.full((10, 6, 3), "x"))
    with pytest.raises(ClipFormatError, match=r"key 'arms' must hold numbers, got dtype <U1"):
        load_clip(tmp_path / "text.npz")
    np.savez(tmp_path / "objects.npz", fps=30.0, arms=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ClipFormatError, match="holds Python objects, which are not loaded") as e:
        load_clip(tmp_path / "objects.npz")
    assert "unsafely" not in str(e.value)  # numpy's advice to load it anyway is not passed on
    # convert goes on with the other files and names the bad ones (the input, not the output)
    good = save_clip(Clip(fps=30.0, arms=np.zeros((10, 6, 3))), tmp_path / "good.npz")
    np.savez(tmp_path / "empty.npz", fps=30.0, arms=np.zeros((0, 6, 3)))
    out = tmp_path / "out"
    assert main(["convert", str(tmp_path / "text.npz"), str(tmp_path / "empty.npz"), str(good), "--out", str(out),
                 "--quiet"]) == 1  # fmt: skip
    err = capsys.readouterr().err
    assert "text.npz: key 'arms' must hold numbers" in err and "empty.npz: no frames" in err
    assert (out / "good.npz").is_file() and not (out / "text.npz").exists()
    assert main(["convert", str(good), "--out", str(tmp_path / "x.npz"), "--fps", "-5"]) == 2
    assert "--fps must be a plausible frame rate, 1 to 1000 fps, got -5" in capsys.readouterr().err
    assert main(["convert", str(good), "--out", str(tmp_path / "x.npz"), "--fps", "5000"]) == 2
    assert "--fps must be a plausible frame rate, 1 to 1000 fps, got 5000" in capsys.readouterr().err


def test_run_refuses_an_empty_clip_and_the_same_sink_twice(tmp_path, capsys):
    np.savez(tmp_path / "empty.npz", fps=30.0, arms=np.zeros((0, 6, 3)))
    assert main(["run", "--source", f"replay:{tmp_path / 'empty.npz'}", "--sink", f"record:{tmp_path / 'o.npz'}",
                 "--log-level", "error"]) == 2  # fmt: skip
    assert "the clip has no frames" in capsys.readouterr().err
    rec = f"record:{tmp_path / 'o.npz'}"
    assert _run(tmp_path, "--sink", rec, "--sink", rec) == 2
    assert "drives what" in capsys.readouterr().err and not (tmp_path / "o.npz").exists()


def test_servo_settings_that_are_not_rates_are_refused():
    from b2h_robot.bus.hand_bus import BusOptions, HandBus
    from b2h_robot.common.uri import UriError
    from b2h_robot.profiles import load_hand_profile
    from b2h_robot.sinks.registry import make_sink

    with pytest.raises(UriError, match="'baud' must be a positive rate"):
        make_sink("dynamixel:/dev/ttyNOPE?hand=leap_right&baud=0")
    # a rate the servos cannot run at: refused when the URI is read (exit 2), not by the SDK at open (exit 1)
    with pytest.raises(UriError, match=r"'baud' 12345 is not a rate dynamixel servos run at; choose from \[9600, "):
        make_sink("dynamixel:/dev/ttyNOPE?hand=leap_right&baud=12345")
    assert make_sink("dynamixel:/dev/ttyNOPE?hand=leap_right&baud=1000000") is not None
    for bad in ("latency_ms=-1", "reconnect_s=-1"):  # (nan is not a float to the URI parser already)
        with pytest.raises(UriError, match="must be a number >= 0"):
            make_sink(f"dynamixel:/dev/ttyNOPE?hand=leap_right&{bad}")
    with pytest.raises(ValueError, match="baud: must be a positive rate"):
        HandBus(load_hand_profile("leap_right"), "/dev/ttyNOPE", baud=0)
    assert BusOptions(latency_ms=0.0).latency_ms == 0.0  # 0 is a real setting (a latency timer of 0-1 ms)


def test_eval_and_the_mujoco_video_check_their_output_before_the_work(tmp_path, capsys):
    pytest.importorskip("mujoco")
    clip = _clip(tmp_path)
    (tmp_path / "folder.png").mkdir()
    assert main(["eval", "--data", str(clip), "--lookahead", "off", "--plot", str(tmp_path / "folder.png")]) == 2
    assert "--plot: " in capsys.readouterr().err
    assert main(["eval", "--data", str(clip), "--lookahead", "off", "--threads", "0"]) == 2
    assert "--threads must be >= 1" in capsys.readouterr().err
    (tmp_path / "v.mp4").mkdir()
    assert _run(tmp_path, "--sink", f"mujoco:leap_right?render={tmp_path / 'v.mp4'}") == 2
    assert "option render: " in capsys.readouterr().err


def test_an_abbreviated_option_is_refused_not_guessed(capsys):
    # argparse's default would take --time-budget as --time-budget-min (5 minutes, not 5 seconds) and --new as
    # --new-baud on the command that writes a servo's EEPROM; here both are errors that name what was typed
    for argv, typed in ((["train", "--data", "C", "--out", "R", "--time-budget", "5"], "--time-budget"),
                        (["hw", "set-baud", "--port", "/dev/null", "--id", "1", "--new-baud", "57600", "--ye"], "--ye"),
                        (["run", "--dur", "1"], "--dur")):  # fmt: skip
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert f"unrecognized arguments: {typed}" in err and "Traceback" not in err, (argv, err)


def test_eval_and_run_leave_no_output_folder_when_they_fail(tmp_path, capsys):
    """--plot (eval) and --metrics-out / --profile (run) make their folders before the work so that a path that
    cannot be written is refused first; a run that then fails removes the folders it made while they are empty."""
    import socket

    bad = tmp_path / "bad.npz"
    np.savez(bad, arms=np.zeros((10, 5, 3)))
    assert main(["eval", "--data", str(bad), "--lookahead", "off", "--plot", str(tmp_path / "p" / "q" / "e.png")]) == 2
    assert "bad.npz" in capsys.readouterr().err and not (tmp_path / "p").exists()
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    try:
        assert main(["run", "--source", f"udp://127.0.0.1:{port}?profile=nao", "--duration", "1", "--log-level",
                     "error", "--metrics-out", str(tmp_path / "m" / "m.json"), "--profile",
                     str(tmp_path / "f" / "p.txt")]) == 2  # fmt: skip
    finally:
        taken.close()
    assert f"cannot bind UDP 127.0.0.1:{port}" in capsys.readouterr().err
    assert not (tmp_path / "m").exists() and not (tmp_path / "f").exists()
    (tmp_path / "keep").mkdir()
    assert main(["eval", "--data", str(bad), "--lookahead", "off", "--plot", str(tmp_path / "keep" / "e.png")]) == 2
    assert (tmp_path / "keep").is_dir()  # a folder that was there stays


def test_hw_calibrate_and_bench_leave_no_output_folder_when_they_fail(tmp_path, capsys):
    """hw calibrate --out (an unplugged port) and bench --variants-dir (a model that is not there) make their folders
    when they check them; the command failing after that removes them again while they are empty."""
    out = tmp_path / "cal" / "sub" / "hand.calibration.toml"
    assert main(["hw", "calibrate", "--port", "/dev/ttyNOPE", "--hand", "leap_right", "--out", str(out),
                 "--yes", "--range-seconds", "1"]) == 1  # fmt: skip  (hw: a bus that fails is exit 1)
    assert "/dev/ttyNOPE: no such serial port" in capsys.readouterr().err and not (tmp_path / "cal").exists()
    assert main(["bench", "--runs", "1", "--variants", "--variants-dir", str(tmp_path / "v" / "w"),
                 "--model", str(tmp_path / "nope.onnx")]) == 2  # fmt: skip
    assert "nope.onnx" in capsys.readouterr().err and not (tmp_path / "v").exists()


def test_refuse_overwriting_inputs_sees_one_file_through_any_name(tmp_path, monkeypatch):
    import os

    from b2h_robot.common.paths import refuse_overwriting_inputs

    monkeypatch.chdir(tmp_path)
    (tmp_path / "in.npz").write_bytes(b"x")
    os.symlink(tmp_path / "in.npz", tmp_path / "link.npz")
    os.link(tmp_path / "in.npz", tmp_path / "hard.npz")
    for out in ("in.npz", "./in.npz", str(tmp_path / "in.npz"), "link.npz", "hard.npz", "sub/../in.npz"):
        with pytest.raises(ValueError, match=r"--out: .* is the input \(in.npz\); writing it would destroy"):
            refuse_overwriting_inputs([("--out", out)], [("the input", "in.npz")])
    with pytest.raises(ValueError, match="--profile: m.json is also --metrics-out's file"):
        refuse_overwriting_inputs([("--metrics-out", "m.json"), ("--profile", "./m.json")])
    refuse_overwriting_inputs([("--out", "new.npz"), ("--metrics-out", "m.json")], [("the input", "in.npz")])


@pytest.mark.parametrize("command", [["run", "--duration", "1"], ["info"], ["bench", "--runs", "500"],
                                     ["eval", "--data", "x.npz"]])  # fmt: skip
def test_an_empty_model_path_is_refused_by_name_not_taken_for_the_current_folder(command, capsys):
    """QA: ``--model ''`` was read as the current folder ('generator model .: a folder, expected an ONNX model')."""
    assert main([*command, "--model", ""]) == 2
    err = capsys.readouterr().err
    assert "model '': an empty path names no model" in err and "generator model ." not in err
