"""``b2h-robot run --sink dynamixel:<pty>?hand=leap_right`` on the virtual bus, with faults injected."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk (the 'dynamixel' extra) is not installed")

from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.testing import virtual_bus_for_profile  # noqa: E402


def test_run_drives_leap_on_the_virtual_bus_with_faults(tmp_path, gesture_clip):
    profile = load_hand_profile("leap_right")
    clip = gesture_clip
    with virtual_bus_for_profile(profile) as vb:
        emu = vb.emulator
        emu.faults.corrupt_prob = 0.03
        emu.faults.drop_prob = 0.02
        rc = main(["run", "--source", f"replay:{clip}", "--sink",
                   f"dynamixel:{vb.path}?hand=leap_right&read_every=2&policy=reboot", "--duration", "2.5",
                   "--metrics-out", str(tmp_path / "m.json"), "--log-level", "error"])  # fmt: skip
        assert rc == 0
        vb.drain()
    m = json.loads((tmp_path / "m.json").read_text())["sinks"]["dynamixel:leap_right"]
    assert m["ticks"] > 100 and m["goals_sent"] + sum(m["ticks_dropped"].values()) == m["ticks"]
    assert sum(m["ticks_dropped"].values()) == 0
    assert m["wire"]["corrupt"] + m["wire"]["timeouts"] > 0  # the faults happened and were absorbed
    assert m["silent_ids"] == [] and not m["limp"]
    st = emu.stats
    assert st.sync_write_addresses[116] == m["goals_sent"] + 1  # one per tick, plus "hold position" at open
    goals = emu.sync_write_values(116)
    from b2h_robot.bus.hand_bus import HandBus

    bus = HandBus(profile, vb.path)
    for g in goals:
        ticks = np.array([g[a.id] for a in profile.actuators])
        assert np.all(ticks >= bus._tick_lo) and np.all(ticks <= bus._tick_hi)
    moved = np.ptp(np.array([[g[a.id] for a in profile.actuators] for g in goals]), axis=0)
    assert moved.max() > 20  # the hand did move with the gesture
    assert not any(s.torque_on for s in emu.servos)  # shutdown: rest, then torque off


def test_the_status_line_counts_the_commands_an_unplugged_hand_missed(tmp_path, gesture_clip, capsys):
    """The node's status line said dropped=0 while the servo sink dropped every tick of an unplugged bus (only the
    sink's metrics had ticks_dropped): it now carries commands_dropped, the sinks' ticks without a command."""
    import threading

    profile = load_hand_profile("leap_right")
    cfg = tmp_path / "node.toml"
    cfg.write_text(f'[source]\nuri = "replay:{gesture_clip}"\n[node]\nstatus_every_s = 0.5\n')
    with virtual_bus_for_profile(profile) as vb:
        pull = threading.Timer(0.8, vb.unplug)
        pull.start()
        try:
            rc = main(["run", "--config", str(cfg), "--source", f"replay:{gesture_clip}", "--sink",
                       f"dynamixel:{vb.path}?hand=leap_right", "--duration", "2.5", "--log-level", "info",
                       "--log-format", "json", "--metrics-out", str(tmp_path / "m.json")])  # fmt: skip
        finally:
            pull.cancel()
    # the node keeps running without its hand (docs/bringup.md), and says so; it ends unplugged, so the rest pose
    # and torque off could not be sent: a failed run (exit 1), not a clean stop
    assert rc == 1
    status = [json.loads(ln) for ln in capsys.readouterr().err.splitlines()
              if ln.startswith("{") and json.loads(ln).get("event") == "status"]  # fmt: skip
    assert status and all("commands_dropped" in s for s in status)
    m = json.loads((tmp_path / "m.json").read_text())["sinks"]["dynamixel:leap_right"]
    assert m["ticks_dropped"]["disconnected"] > 0
    assert status[-1]["commands_dropped"] > 0 and status[-1]["commands_dropped"] <= sum(m["ticks_dropped"].values())
