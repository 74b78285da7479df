"""``b2h-robot show``: options that do not apply are refused, not silently ignored; an empty clip is named as such."""

from __future__ import annotations

import numpy as np
import pytest

from b2h_robot.cli.main import TRACEBACK_ENV
from b2h_robot.cli.main import main as cli_main
from b2h_robot.formats.clip import Clip, save_clip

pytest.importorskip("matplotlib", reason="b2h-robot show needs the 'viz' extra (matplotlib)")


def _err_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and err[1] == f"  ({TRACEBACK_ENV}=1 shows the traceback)", err
    return err[0]


def test_joint_map_on_a_clip_that_is_not_bvh_is_refused(tmp_path, capsys):
    clip = save_clip(Clip(fps=30.0, arms=np.zeros((5, 6, 3))), tmp_path / "c.npz")
    png = tmp_path / "c.png"
    assert cli_main(["show", str(clip), "--out", str(png), "--joint-map", "no_such_map"]) == 2
    line = _err_line(capsys)
    assert "--joint-map no_such_map" in line and ".bvh" in line
    assert not png.exists()


def test_a_clip_with_no_frames_is_named_not_the_time_options(tmp_path, capsys):
    clip = save_clip(Clip(fps=30.0, arms=np.zeros((0, 6, 3))), tmp_path / "empty.npz")
    png = tmp_path / "e.png"
    assert cli_main(["show", str(clip), "--out", str(png)]) == 2
    line = _err_line(capsys)
    assert "empty.npz" in line and "no frames" in line
    assert "--start-s" not in line  # not given: the message blamed options the user never gave
    assert not png.exists()
