"""``b2h-robot demo --out``: refused before the run when it is empty, a foreign non-empty folder, or holds a
folder where the demo writes a file; a previous demo's output folder (``scripts/demo.sh`` reruns into
demo_out/) is written again."""

from __future__ import annotations

import json

import numpy as np

from b2h_robot.cli.main import TRACEBACK_ENV, main

QUICK = ["--seconds", "1", "--no-sim"]


def _one_line(capsys) -> str:
    """The refusal's one line, printed by b2h_robot.cli.main (its hint on the traceback after it, nothing else)."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and err[1] == f"  ({TRACEBACK_ENV}=1 shows the traceback)", err
    return err[0]


def test_empty_out_is_refused_and_nothing_is_written_in_the_current_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--out", "", *QUICK]) == 2
    assert _one_line(capsys).startswith("b2h-robot demo: --out '': no folder named")
    assert list(tmp_path.iterdir()) == []


def test_foreign_non_empty_out_is_refused_and_left_as_it_is(tmp_path, capsys):
    out = tmp_path / "dm3"
    out.mkdir()
    np.savez(out / "recording.npz", mine=np.arange(5))
    before = (out / "recording.npz").read_bytes()
    assert main(["demo", "--out", str(out), *QUICK]) == 2
    line = _one_line(capsys)
    assert line.startswith(f"b2h-robot demo: --out {out}: the folder is not empty and is not a previous demo's output")
    assert "the demo would overwrite recording.npz" in line
    assert (out / "recording.npz").read_bytes() == before and sorted(p.name for p in out.iterdir()) == [
        "recording.npz"]
    (out / "metrics.json").write_text(json.dumps({"frames_out": 3}))  # metrics of something else: still foreign
    assert main(["demo", "--out", str(out), *QUICK]) == 2
    assert "would overwrite recording.npz, metrics.json" in _one_line(capsys)


def test_a_folder_where_an_output_file_goes_is_refused_before_the_run(tmp_path, capsys):
    out = tmp_path / "dm2"
    (out / "metrics.json").mkdir(parents=True)
    assert main(["demo", "--out", str(out), *QUICK]) == 2
    assert _one_line(capsys) == (f"b2h-robot demo: --out {out}: {out / 'metrics.json'} is a folder; the demo writes "
                                 "the file metrics.json there (move it, or another --out)")
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]  # nothing was run or written


def test_rerun_into_a_previous_demo_output_works(tmp_path, capsys):
    out = tmp_path / "demo_out"
    assert main(["demo", "--out", str(out), *QUICK]) == 0
    first = json.loads((out / "metrics.json").read_text())
    (out / "notes.txt").write_text("mine")  # a file of the user's beside the outputs stays
    capsys.readouterr()
    assert main(["demo", "--out", str(out), *QUICK]) == 0
    second = json.loads((out / "metrics.json").read_text())
    assert second["frames_out"] == first["frames_out"] and (out / "notes.txt").read_text() == "mine"
    (out / "metrics.json").unlink()  # a run that stopped after the input clip is still the demo's folder
    assert main(["demo", "--out", str(out), *QUICK]) == 0
    # a rerun without the simulation does not leave the last run's video beside its own outputs
    (out / "demo.mp4").write_bytes(b"an older run's video")
    (out / "demo_frame.png").write_bytes(b"an older run's frame")
    assert main(["demo", "--out", str(out), *QUICK]) == 0
    assert not (out / "demo.mp4").exists() and not (out / "demo_frame.png").exists()
    assert (out / "notes.txt").read_text() == "mine"


def test_an_empty_existing_folder_is_used(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert main(["demo", "--out", str(out), *QUICK]) == 0
    assert (out / "input_arms.npz").is_file() and (out / "recording.npz").is_file()
