"""``b2h-robot demo`` stopped by SIGTERM (``kill``, ``timeout``) as by Ctrl-C: the node's shutdown closes the
recordings, so that what was streamed up to the signal is readable."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from b2h_robot.formats.clip import load_clip


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_mid_run_leaves_closed_readable_recordings(tmp_path, sig):
    out = tmp_path / "demo"
    # 600 s of clip: the node runs for tens of seconds, the signal comes while it streams
    p = subprocess.Popen([sys.executable, "-m", "b2h_robot", "demo", "--out", str(out), "--seconds", "600",
                          "--no-sim"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "recording.mcap").exists() and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.1)  # the mcap sink opens its file when the node opens: the node runs from then on
        time.sleep(1.0)
        assert p.poll() is None, p.communicate()
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 130, (p.returncode, err)
    assert "interrupted" in err
    rec = load_clip(out / "recording.npz")  # what was streamed up to the signal
    assert rec.n_frames > 0
    try:
        from mcap.reader import make_reader
    except ImportError:
        return
    with open(out / "recording.mcap", "rb") as f:
        summary = make_reader(f).get_summary()  # a file cut in a record: RecordLengthLimitExceeded
    assert summary is not None and summary.statistics.message_count > 0
