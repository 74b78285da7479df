"""QA round 2: one serial port named two ways is one bus; hand profiles given as file paths."""

from __future__ import annotations

import os

import numpy as np
import pytest

from b2h_robot.cli.main import main
from b2h_robot.formats.clip import Clip, save_clip
from b2h_robot.profiles import load_hand_profile
from b2h_robot.testing import virtual_bus_for_profile


def _clip(tmp_path):
    t = np.arange(60) / 30.0
    arms = np.zeros((60, 6, 3))
    arms[:, 2, 2] = -1.0 + 0.3 * np.sin(t)
    return save_clip(Clip(fps=30.0, arms=arms, hands=np.zeros((60, 2, 16, 3))), tmp_path / "in.npz")


def _run(tmp_path, *extra: str) -> int:
    return main(["run", "--source", f"replay:{_clip(tmp_path)}?speed=0", "--duration", "1", "--log-level", "error",
                 "--ood-prior", "off", *extra])  # fmt: skip


@pytest.mark.parametrize("how", ["symlink", "resolved"])
def test_one_port_named_two_ways_is_refused_before_any_goal_is_sent(tmp_path, capsys, how):
    """A pty and a link to it (``/dev/ttyUSB0`` beside ``/dev/serial/by-id/...``) are one bus: the second sink would
    interleave a second hand's goals with the first's."""
    with virtual_bus_for_profile(load_hand_profile("leap_right")) as vb:
        other = tmp_path / "by-id-link"
        if how == "symlink":
            os.symlink(vb.path, other)
        else:
            other = os.path.realpath(vb.path)
            if other == vb.path:  # the pty's own name is already resolved: reach it through /dev/pts/../pts
                other = os.path.join(os.path.dirname(other), "..", os.path.basename(os.path.dirname(other)),
                                     os.path.basename(other))  # fmt: skip
        a, b = f"dynamixel:{vb.path}?hand=leap_right", f"dynamixel:{other}?hand=leap_left"
        assert _run(tmp_path, "--sink", a, "--sink", b) == 2
        err = capsys.readouterr().err
        vb.drain()
        assert a in err and b in err and "already does" in err
        assert vb.emulator.sync_write_values(116) == []  # refused at start: no goal reached the servos


def test_two_distinct_ports_are_not_one_target(tmp_path):
    from b2h_robot.node.build import port_identity

    f1, f2 = tmp_path / "a", tmp_path / "b"
    f1.write_text(""), f2.write_text("")
    os.symlink(f1, tmp_path / "link")
    assert port_identity(f1) != port_identity(f2)
    assert port_identity(f1) == port_identity(tmp_path / "link")
    assert port_identity(tmp_path / "missing") == ("path", str(tmp_path / "missing"))
