"""A config file's ``[stream] window_frames`` that the model cannot run is refused naming the file, the field and the
value, as the other config errors are (a window over the model's 64 frames used to be refused as
``stream.window_frames: window_frames must be ...``, without the file)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from b2h_robot.formats.clip import Clip, save_clip

ROOT = Path(__file__).resolve().parents[1]


def _config(tmp_path: Path, window_frames: int) -> Path:
    arms = np.zeros((60, 6, 3))
    clip = save_clip(Clip(fps=30.0, arms=arms, hands=np.zeros((60, 2, 16, 3))), tmp_path / "in.npz")
    cfg = tmp_path / "bad_window.toml"
    cfg.write_text(
        f'[source]\nuri = "replay:{clip}?speed=0"\n\n[sinks]\nuris = ["record:{tmp_path / "rec.npz"}"]\n\n'
        f"[stream]\nlookahead_frames = 4\nwindow_frames = {window_frames}\n"
    )
    return cfg


@pytest.mark.parametrize("window_frames,problem", [
    (128, "must be 0 (the model's streaming window, 32 frames) or a positive multiple of 4 up to the model's trained "
          "window of 64 frames"),
    (68, "up to the model's trained window of 64 frames"),
    (7, "must be 0 (the model's streaming window) or a positive multiple of 4"),
])  # fmt: skip
def test_a_bad_window_in_a_config_file_names_the_file_the_field_and_the_value(tmp_path, window_frames, problem):
    cfg = _config(tmp_path, window_frames)
    r = subprocess.run([sys.executable, "-m", "b2h_robot", "run", "--config", str(cfg), "--duration", "1",
                        "--log-level", "error"], cwd=ROOT, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert f"{cfg}: stream.window_frames" in r.stderr, r.stderr
    assert problem in r.stderr and f"got {window_frames}" in r.stderr, r.stderr
    assert not (tmp_path / "rec.npz").exists()
