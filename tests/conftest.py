"""Fixtures shared by several test modules."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from b2h_robot.formats.clip import Clip, save_clip


@pytest.fixture
def gesture_clip(tmp_path) -> str:
    """A 4 s, 30 fps arm-only clip (shoulders down and swinging, elbows bending) saved in ``tmp_path``."""
    t = np.arange(4 * 30) / 30.0
    arms = np.zeros((len(t), 6, 3), np.float32)
    arms[:, 2, 2] = -1.1 + 0.5 * np.sin(2.0 * t)  # shoulders down and swinging
    arms[:, 3, 2] = 1.1 - 0.5 * np.sin(2.0 * t)
    arms[:, 4, 1] = 0.8 * np.sin(3.0 * t)
    arms[:, 5, 1] = -0.8 * np.sin(3.0 * t)
    path = tmp_path / "clip.npz"
    save_clip(Clip(fps=30.0, arms=arms), path)
    return str(path)



@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A tiny training run, made once per test session for the tests that need a real checkpoint (torch): its
    ``best.pt`` and the clips it was trained on."""
    pytest.importorskip("torch", reason="a training checkpoint needs the train extra (torch)")
    from b2h_robot.cli.main import main

    root = tmp_path_factory.mktemp("tiny_run")
    corp, out = root / "corp", root / "r"
    assert main(["synth", "--speakers", "3", "--minutes", "0.3", "--out", str(corp), "--quiet"]) == 0
    assert main(["train", "--data", str(corp), "--out", str(out), "--epochs", "1", "--size", "16", "--threads", "1",
                 "--batch-size", "4", "--max-steps-per-epoch", "2"]) == 0
    return out / "best.pt", corp

_REPO = Path(__file__).resolve().parents[1]


#: what tools and the two README commands leave in the repository by design (all in .gitignore)
_TOOL_OUTPUTS = {".git", ".venv", "__pycache__", ".pytest_cache", ".ruff_cache", ".hypothesis", "demo_out", "build",
                 "dist", "runs", "MUJOCO_LOG.TXT"}  # fmt: skip


def _repo_files() -> set[str]:
    """Every file under the repository but the tools' own (:data:`_TOOL_OUTPUTS`, ``*.egg-info``)."""
    out = set()
    for folder, dirs, files in os.walk(_REPO):  # the tools' folders pruned, not walked (.venv holds thousands)
        dirs[:] = [d for d in dirs if d not in _TOOL_OUTPUTS and not d.endswith(".egg-info")]
        rel = Path(folder).relative_to(_REPO)
        out.update((rel / f).as_posix() for f in files if f not in _TOOL_OUTPUTS)
    return out


@pytest.fixture(scope="session", autouse=True)
def no_test_writes_into_the_repository():
    """A test that runs a command with its default outputs (``configs/default.toml`` records to
    ``node_recording.npz`` in the current folder) must give its own paths under ``tmp_path``: at the end of the
    session no new file may have appeared in the repository."""
    before = _repo_files()
    yield
    new = sorted(_repo_files() - before)
    assert not new, f"tests wrote into the repository: {new[:10]}"
