"""``b2h-robot run`` as a subprocess: a live UDP source, SIGINT mid-run, a complete recording after."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from b2h_robot.formats.clip import load_clip


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _run_process(args: list[str]) -> subprocess.Popen:
    """``b2h-robot run ARGS --log-format json`` as a process, its log lines readable from ``stderr`` as they come."""
    cmd = [sys.executable, "-m", "b2h_robot", "run", *args, "--log-format", "json"]
    return subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _read_until(proc: subprocess.Popen, event: str) -> str:
    """The process's log lines up to the first one of ``event`` (returned; "" when the log ended before it)."""
    line = proc.stderr.readline()
    while line and f'"{event}"' not in line:
        line = proc.stderr.readline()
    return line


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_run_leaves_a_complete_recording(tmp_path, sig):
    port = _free_udp_port()
    rec = tmp_path / "rec.npz"
    metrics = tmp_path / "metrics.json"
    cmd = [sys.executable, "-m", "b2h_robot", "run", "--source", f"udp://127.0.0.1:{port}?profile=nao",
           "--sink", f"record:{rec}?hands=leap_right", "--metrics-out", str(metrics), "--rate", "60",
           "--log-format", "json"]  # fmt: skip
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        lines = [proc.stderr.readline()]  # up to the node_open log line: the socket is bound
        while '"node_open"' not in lines[-1] and len(lines) < 5 and lines[-1]:
            lines.append(proc.stderr.readline())  # e.g. ood_prior_off for a model without b2h.ood
        assert '"node_open"' in lines[-1], lines
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < 1.5:
            joints = {"LShoulderPitch": 1.2 + 0.3 * np.sin(k / 20), "RShoulderPitch": 1.0, "LElbowRoll": -0.6}
            tx.sendto(json.dumps({"t": k / 60, "joints": joints}).encode(), ("127.0.0.1", port))
            tx.sendto(b"garbage", ("127.0.0.1", port))
            k += 1
            time.sleep(1 / 60)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
    finally:
        tx.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    logs = [json.loads(x) for x in err.splitlines() if x.startswith("{")]
    assert any(x["event"] == "signal" and x["signal"] == sig.name for x in logs)
    assert logs[-1]["event"] == "node_stopped"
    clip = load_clip(rec)  # complete and readable
    m = json.loads(metrics.read_text())
    assert clip.n_frames == m["frames_out"] > 30
    assert clip.extra["robot_leap_right"].shape == (clip.n_frames, 16)
    assert m["frames_in"] > 50 and m["rejected"]["bad_json"] >= 50 and m["dropped"] >= 50
    assert set(m["latency"]) >= {"end_to_end", "tick", "poll", "infer"}


def test_bad_config_fails_with_field_and_value(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[source]\nuri = "vmc://127.0.0.1:0"\n[node]\nrate_hz = 500\n')
    r = subprocess.run([sys.executable, "-m", "b2h_robot", "run", "--config", str(cfg)], capture_output=True, text=True,
                       timeout=60)  # fmt: skip
    assert r.returncode == 2
    assert "rate_hz" in r.stderr and "500" in r.stderr


def test_profile_writes_the_per_stage_cpu_table(tmp_path):
    """``--profile`` accounts each stage's thread CPU time and writes the table; the rows add up to the process."""
    from b2h_robot.formats.clip import Clip, save_clip

    t = np.arange(90) / 30.0
    arms = np.zeros((90, 6, 3))
    arms[:, 2, 2] = -1.0 + 0.3 * np.sin(t)
    arms[:, 3, 2] = 1.0
    clip_path = save_clip(Clip(fps=30.0, arms=arms, hands=np.zeros((90, 2, 16, 3))), tmp_path / "in.npz")
    table, js = tmp_path / "cpu.md", tmp_path / "cpu.json"
    for out in (table, js):
        cmd = [sys.executable, "-m", "b2h_robot", "run", "--source", f"replay:{clip_path}?speed=0",
               "--sink", f"record:{tmp_path / 'rec.npz'}?hands=amazinghand_right", "--profile", str(out),
               "--log-level", "warning"]  # fmt: skip
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
    text = table.read_text()
    for stage in ("drain, decode and admit input", "tick pose", "retarget amazinghand_right", "model (network)",
                  "window resample", "rest of the loop"):  # fmt: skip
        assert stage in text, text
    assert "\nmachine: " in text and "logical CPUs" in text, text  # where the figures were measured
    d = json.loads(js.read_text())
    assert d["machine"]["logical_cpus"] == os.cpu_count() and d["machine"]["cpu"], d["machine"]
    assert d["ticks"] > 150
    stages = {s["stage"]: s for s in d["stages"]}
    # about 90 windows, two per network call with the default speculative windows
    assert stages["model (network)"]["calls"] >= 40 and stages["model (network)"]["cpu_s"] > 0
    total = sum(s["cpu_s"] for s in d["stages"])
    assert total == pytest.approx(d["process_cpu_s"], rel=0.05, abs=0.02)


def test_machine_summary_reads_x86_and_arm_cpuinfo(tmp_path):
    """The profile's machine line: the CPU model and vector extensions from x86 and from ARM-board cpuinfo."""
    from b2h_robot.node.profile import machine_summary

    x86 = tmp_path / "x86"
    x86.write_text("processor\t: 0\nmodel name\t: Intel(R) Xeon(R) Processor\nflags\t\t: fpu sse avx2 avx512f\n\n"
                   "processor\t: 1\nmodel name\t: Intel(R) Xeon(R) Processor\nflags\t\t: fpu sse avx2 avx512f\n")
    m = machine_summary(str(x86))
    assert m["cpu"] == "Intel(R) Xeon(R) Processor" and m["vector"] == ["avx512f", "avx2"]
    arm = tmp_path / "arm"  # a Raspberry Pi 4's layout: Features per core, the board in Model
    arm.write_text("processor\t: 0\nBogoMIPS\t: 108.00\nFeatures\t: fp asimd evtstrm crc32 cpuid\n\n"
                   "Hardware\t: BCM2835\nModel\t\t: Raspberry Pi 4 Model B Rev 1.4\n")
    m = machine_summary(str(arm))
    assert m["cpu"] == "Raspberry Pi 4 Model B Rev 1.4" and m["vector"] == ["asimd"]
    m = machine_summary(str(tmp_path / "missing"))  # no cpuinfo (macOS, Windows): still a summary
    assert m["cpu"] and m["logical_cpus"] == os.cpu_count()


def test_run_with_speculate_from_a_config_file(tmp_path):
    """``[stream] speculate = true`` in a config file: a paced replay through the worker thread takes about every
    other window as computed ahead, with no model errors."""
    from b2h_robot.formats.clip import Clip, save_clip

    t = np.arange(75) / 30.0
    arms = np.zeros((75, 6, 3))
    arms[:, 2, 2] = -1.0 + 0.3 * np.sin(2 * t)
    arms[:, 3, 2] = 1.0 - 0.2 * np.sin(3 * t)
    clip_path = save_clip(Clip(fps=30.0, arms=arms, hands=np.zeros((75, 2, 16, 3))), tmp_path / "in.npz")
    cfg = tmp_path / "spec.toml"
    cfg.write_text(f'[source]\nuri = "replay:{clip_path}"\n[stream]\nspeculate = true\n')
    metrics = tmp_path / "m.json"
    r = subprocess.run([sys.executable, "-m", "b2h_robot", "run", "--config", str(cfg), "--metrics-out", str(metrics),
                        "--log-level", "warning"], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    c = json.loads(metrics.read_text())["counters"]
    assert c.get("model_errors", 0) == 0 and c["inferences"] > 40, c
    assert c["speculative_windows"] >= 0.3 * c["inferences"], c


def test_ctrl_c_again_after_the_clean_stop_keeps_exit_status_zero(tmp_path):
    """QA: a second Ctrl-C shortly after the first (the node already at rest, its recording written) killed the
    process while the interpreter shut down (Python puts the default action back on the signals it handled), exit
    130 after a clean stop.  Here SIGINT keeps arriving every few milliseconds until the process has gone."""
    port = _free_udp_port()
    rec = tmp_path / "rec.npz"
    proc = _run_process(["--source", f"udp://127.0.0.1:{port}?profile=nao", "--sink", f"record:{rec}?hands=leap_right"])
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        assert _read_until(proc, "node_open")
        for k in range(30):
            tx.sendto(json.dumps({"t": k / 60, "joints": {"LShoulderPitch": 1.2}}).encode(), ("127.0.0.1", port))
            time.sleep(1 / 60)
        proc.send_signal(signal.SIGINT)
        assert '"node_stopped"' in _read_until(proc, "node_stopped")
        t0 = time.monotonic()
        while proc.poll() is None and time.monotonic() - t0 < 20:
            proc.send_signal(signal.SIGINT)  # the impatient second (third, ...) Ctrl-C
            time.sleep(0.002)
        err = proc.stderr.read()
    finally:
        tx.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "interrupted" not in err
    assert load_clip(rec).n_frames > 0  # the recording is whole


def test_unknown_joint_names_in_used_frames_are_not_counted_as_dropped(tmp_path):
    """QA: a sender whose ``joints`` carried one name the arm profile does not know had every frame counted as
    dropped (``dropped`` = frames in + garbage) although each was used; now the name is counted as ignored."""
    port = _free_udp_port()
    metrics = tmp_path / "m.json"
    proc = _run_process(["--source", f"udp://127.0.0.1:{port}?profile=nao", "--sink", f"record:{tmp_path / 'r.npz'}",
                         "--metrics-out", str(metrics)])  # fmt: skip
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        assert _read_until(proc, "node_open")
        for k in range(40):
            joints = {"LShoulderPitch": 1.2 + 0.01 * k, "Foo": 1.0}
            tx.sendto(json.dumps({"t": k / 60, "joints": joints}).encode(), ("127.0.0.1", port))
            time.sleep(1 / 60)
        tx.sendto(b"garbage", ("127.0.0.1", port))
        time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    finally:
        tx.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    m = json.loads(metrics.read_text())
    assert m["frames_in"] == 40 and m["dropped"] == 1 and m["rejected"] == {"bad_json": 1}, m
    assert m["source"]["ignored"] == {"unknown_joint": 40}


def test_a_run_refused_as_it_opens_logs_why_in_node_stopped(tmp_path):
    """QA: a UDP port already held (exit 2) or a servo port that is not there (exit 1): the node_stopped log line
    said failed=None.  It names the failure now; no --metrics-out is left (nothing ran)."""
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", 0))
    port = holder.getsockname()[1]
    runs = [
        (2, ["--source", f"udp://127.0.0.1:{port}", "--sink", f"record:{tmp_path / 'a.npz'}"], str(port)),
        (1, ["--source", f"udp://127.0.0.1:{_free_udp_port()}", "--sink",
             f"dynamixel:{tmp_path / 'ttyNOPE'}?hand=leap_right", "--sink", f"record:{tmp_path / 'b.npz'}"], "ttyNOPE"),
    ]  # fmt: skip
    try:
        for k, (code, args, words) in enumerate(runs):
            metrics = tmp_path / f"m{k}" / "metrics.json"
            r = subprocess.run([sys.executable, "-m", "b2h_robot", "run", *args, "--duration", "2",
                                "--metrics-out", str(metrics), "--log-format", "json"],
                               capture_output=True, text=True, timeout=60)  # fmt: skip
            assert r.returncode == code, r.stderr
            stopped = [json.loads(x) for x in r.stderr.splitlines() if '"node_stopped"' in x]
            assert stopped and stopped[-1]["failed"] and words in stopped[-1]["failed"], r.stderr
            assert not metrics.parent.exists()
    finally:
        holder.close()
