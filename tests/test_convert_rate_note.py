"""convert of a dataset root without --fps keeps an off-rate take at its own rate, and the note says so (it said
'resampled to 0 fps'); with --fps the note names the rate it was resampled to."""

from __future__ import annotations

import json

import dataset_trees as trees

from b2h_robot.cli.main import main
from b2h_robot.formats.bvh import BvhMotion, write_bvh


def test_convert_notes_an_off_rate_zeggs_take_as_kept(tmp_path, capsys):
    trees.write_zeggs(tmp_path / "zg")
    src = trees.bvh_source("zeggs")
    odd = tmp_path / "zg" / "clean" / "013_Happy_2_x_1_0.bvh"
    write_bvh(odd, BvhMotion(src.skeleton, 1.0 / 30.0, src.values[:100].copy()))
    assert main(["convert", str(tmp_path / "zg"), "--out", str(tmp_path / "o1"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"note: {odd}: 30 fps, not the dataset's documented 60 fps; used as it is" in err, err
    assert "resampled to 0 fps" not in err
    rec = json.loads((tmp_path / "o1" / "split.json").read_text())
    rec = rec[0] if isinstance(rec, list) else rec
    text = json.dumps(rec)
    assert '"to_fps": 0' not in text and '"to_fps": 30.0' in text, text
    assert main(["convert", str(tmp_path / "zg"), "--out", str(tmp_path / "o2"), "--quiet", "--fps", "25"]) == 0
    assert f"note: {odd}: 30 fps, not the dataset's documented 60 fps; resampled to 25 fps" in capsys.readouterr().err
