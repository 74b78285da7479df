"""``b2h-robot show``: a stick-figure PNG from a clip or a motion file."""

from __future__ import annotations

import numpy as np
import pytest

from b2h_robot.cli.main import main as cli_main
from b2h_robot.formats.clip import Clip, save_clip
from b2h_robot.skeleton.anatomy import named_shape

pytest.importorskip("matplotlib", reason="b2h-robot show needs the 'viz' extra (matplotlib)")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _clip(t: int = 12) -> Clip:
    arms = np.zeros((t, 6, 3))
    arms[:, 2, 2] = np.linspace(-1.3, -0.3, t)
    arms[:, 3, 2] = np.linspace(1.3, 0.3, t)
    hands = np.stack([np.stack([named_shape("fist", 0), named_shape("open", 1)])] * t)
    return Clip(fps=30.0, arms=arms, hands=hands, meta={"source_file": "synthetic"})


def test_show_writes_a_small_png(tmp_path, capsys):
    p = save_clip(_clip(), tmp_path / "c.npz")
    out = tmp_path / "c.png"
    assert cli_main(["show", str(p), "--out", str(out), "--frames", "3"]) == 0
    data = out.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert 5_000 < len(data) < 200_000
    assert "3 frames of 12" in capsys.readouterr().out


def test_show_reads_bvh_and_time_range(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import test_bvh_convention as conv

    from b2h_robot.formats.bvh import write_bvh

    synth = conv._genea_like()
    motion = synth.motion([conv.POSES[n] for n in ("hanging", "pointing", "random0")], conv._trunks(3))
    bvh = write_bvh(tmp_path / "g.bvh", motion)
    out = tmp_path / "g.png"
    assert cli_main(["show", str(bvh), "--out", str(out), "--frames", "2", "--start-s", "0.03"]) == 0
    assert out.read_bytes()[:8] == PNG_MAGIC


def test_show_errors(tmp_path, capsys):
    p = save_clip(_clip(), tmp_path / "c.npz")
    assert cli_main(["show", str(p), "--out", str(tmp_path / "x.png"), "--frames", "0"]) == 2
    assert cli_main(["show", str(tmp_path / "missing.npz"), "--out", str(tmp_path / "x.png")]) == 2
    assert "file not found" in capsys.readouterr().err
    assert cli_main(["show", str(p), "--out", str(tmp_path / "x.png"), "--start-s", "5"]) == 2
    assert "--start-s/--end-s: empty time range 5..the end s (the clip is " in capsys.readouterr().err  # not None


def test_show_checks_its_picture_path_before_drawing(tmp_path, capsys):
    """A folder named like the picture, or the clip itself as --out, are refused before the drawing (a folder gave
    a bare '[Errno 21] Is a directory' after it)."""
    p = save_clip(_clip(), tmp_path / "c.npz")
    (tmp_path / "dir.png").mkdir()
    assert cli_main(["show", str(p), "--out", str(tmp_path / "dir.png")]) == 2
    assert f"--out: {tmp_path / 'dir.png'} is a folder; expected a file path" in capsys.readouterr().err
    assert cli_main(["show", str(p), "--out", str(tmp_path / "new" / "x.png"), "--frames", "1"]) == 0
    assert "(1 frame of " in capsys.readouterr().out and (tmp_path / "new" / "x.png").is_file()
