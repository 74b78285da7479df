"""`b2h-robot train` stopped by Ctrl-C or SIGTERM, as a real process: exit 130 with "interrupted", a whole last.pt
that --resume continues, and before "interrupted" the epoch last.pt holds and the command that continues the run."""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("torch", reason="training needs the train extra (torch)")
pytest.importorskip("onnx")

from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.train.trainer import load_checkpoint  # noqa: E402

TINY = ["--max-steps-per-epoch", "2", "--size", "16", "--threads", "1", "--batch-size", "4"]


@pytest.fixture(scope="module")
def corp(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus") / "corp"
    assert main(["synth", "--speakers", "3", "--minutes", "0.3", "--out", str(root), "--quiet"]) == 0
    return root


def _default_sigint() -> None:
    """A child of a shell job started with ``&`` inherits SIGINT ignored; Python then never raises KeyboardInterrupt.
    The test restores the default, so that the signal reaches the command as a Ctrl-C would."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(*argv: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "b2h_robot", "train", *argv]
    return subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_default_sigint, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _signal_after(proc: subprocess.Popen, sig: int, marker: str, timeout: float = 240) -> tuple[str, str]:
    """Read the process's stderr until a line holds ``marker``, send ``sig``, return (stdout, stderr) at its end."""
    seen: list[str] = []
    t0 = time.monotonic()
    try:
        while True:
            line = proc.stderr.readline()
            assert line, f"the run ended before {marker!r}: {''.join(seen)}"
            seen.append(line)
            if marker in line:
                break
            assert time.monotonic() - t0 < timeout, "".join(seen)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return out, "".join(seen) + err


def _resume_argv(err: str) -> list[str]:
    """The command after "to continue: " as argv words (b2h-robot train ...)."""
    line = next(x for x in err.splitlines() if "to continue: " in x)
    words = shlex.split(line.split("to continue: ", 1)[1])
    assert words[:2] == ["b2h-robot", "train"] and words[-1] == "--resume", words
    return words[2:]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_mid_training_is_exit_130_with_a_resumable_last_pt(corp, tmp_path, sig):
    out = tmp_path / "r"
    proc = _start("--data", str(corp), "--out", str(out), "--epochs", "500", "--lr", "0.0002", *TINY)
    _, err = _signal_after(proc, sig, "epoch 2:")
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert lines[-1] == "interrupted", lines[-3:]
    assert "Traceback" not in err
    done = load_checkpoint(out / "last.pt")["epoch"]  # whole and loadable
    assert done >= 2
    assert not list(out.glob("*.tmp")), list(out.iterdir())
    # said before "interrupted": the epoch last.pt holds and the command that continues the run
    said = lines[-2]
    assert said.startswith(f"b2h-robot train: stopped; {out / 'last.pt'} holds epoch {done}; to continue: "), said
    argv = _resume_argv(err)
    assert argv[argv.index("--lr") + 1] == "0.0002" and argv[argv.index("--epochs") + 1] == "500"
    # the printed command continues the run (one more epoch here instead of up to 500)
    argv[argv.index("--epochs") + 1] = str(done + 1)
    p = subprocess.run([sys.executable, "-m", "b2h_robot", "train", *argv, "--resume"], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert f"resumed from {out / 'last.pt'} after epoch {done}" in p.stderr
    assert load_checkpoint(out / "last.pt")["epoch"] == done + 1


def test_interrupted_before_any_checkpoint_says_none_was_written(corp, tmp_path):
    """Stopped while the data is read (before the first epoch ends): no checkpoint, and the command to start again
    (without --resume, which would be refused: there is no last.pt)."""
    out = tmp_path / "r"
    proc = _start("--data", str(corp), "--out", str(out), "--epochs", "3", *TINY)
    _, err = _signal_after(proc, signal.SIGTERM, "data: ")
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert lines[-1] == "interrupted"
    said = next(x for x in lines if x.startswith("b2h-robot train: stopped"))
    assert "no checkpoint was written" in said and "--resume" not in said, said
    again = f"b2h-robot train --data {corp} --out {out} --epochs 3 --batch-size 4 --size 16 --threads 1 " \
        "--max-steps-per-epoch 2"  # the options given, in the order of --help
    assert said.endswith(f"to start again: {again}"), said
    assert not (out / "last.pt").exists()


def test_the_sigterm_handler_is_only_installed_while_training(corp, tmp_path, capsys):
    before = signal.getsignal(signal.SIGTERM)
    assert main(["train", "--data", str(corp), "--out", str(tmp_path / "r"), "--epochs", "1", *TINY]) == 0
    assert signal.getsignal(signal.SIGTERM) is before


def test_the_continue_command_leaves_out_defaults_and_init():
    from b2h_robot.train.launch import resume_command

    given = {"data": ["a b/c", "d"], "out": "runs/x", "epochs": 30, "lr": 0.003, "init": "w.pt", "mirror": True,
             "tempo": (1.5, 0.8), "test_speakers": [], "threads": None}
    assert resume_command(given, resume=True) == \
        "b2h-robot train --data 'a b/c' d --out runs/x --lr 0.003 --mirror --tempo 1.5,0.8 --resume"
    assert resume_command(given, resume=False).endswith("--tempo 1.5,0.8 --init w.pt")
