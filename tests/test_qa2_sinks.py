"""QA round 2: one serial port named two ways is one bus; hand profiles given as file paths."""

from __future__ import annotations

import os

import numpy as np
import pytest
from test_cli_user_errors import _run as cli_run  # the replayed clip and quiet run of the CLI tests

from b2h_robot.profiles import load_hand_profile
from b2h_robot.testing import virtual_bus_for_profile


def _run(tmp_path, *extra: str) -> int:
    return cli_run(tmp_path, "--ood-prior", "off", *extra)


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
    from b2h_robot.common.paths import same_file

    f1, f2 = tmp_path / "a", tmp_path / "b"
    f1.write_text(""), f2.write_text("")
    os.symlink(f1, tmp_path / "link")
    assert not same_file(f1, f2)
    assert same_file(f1, tmp_path / "link")
    assert same_file(tmp_path / "missing", tmp_path / "x" / ".." / "missing")  # not there: the resolved path
    assert not same_file(tmp_path / "missing", f1)


def _user_profile(folder, name: str, *, tweak: bool = False):
    """A copy of the shipped leap_right profile saved as ``folder/name.toml`` (``hand.name`` = ``name``)."""
    from b2h_robot.resources import resource_dir

    text = (resource_dir("hw") / "leap_right.toml").read_text()
    text = text.replace('name = "leap_right"', f'name = "{name}"', 1)
    if tweak:  # a different profile under the same name
        text = text.replace("velocity_cap_rad_s = 4.0", "velocity_cap_rad_s = 3.0", 1)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def test_a_profile_given_by_path_drives_a_servo_bus_and_is_recorded_under_its_name(tmp_path):
    prof = _user_profile(tmp_path / "prof", "my_hand")
    rec = tmp_path / "rec.npz"
    with virtual_bus_for_profile(load_hand_profile(prof)) as vb:
        assert _run(tmp_path, "--sink", f"dynamixel:{vb.path}?hand={prof}", "--sink", f"record:{rec}?hands={prof}") == 0
        vb.drain()
        assert len(vb.emulator.sync_write_values(116)) > 0  # goals reached the servos
    with np.load(rec) as z:
        assert [k for k in z.files if k.startswith("robot_")] == ["robot_my_hand"]


def test_the_node_retargets_the_profile_the_sink_loaded_not_one_reloaded_by_name(tmp_path):
    from b2h_robot.node.loop import sink_hand_profiles
    from b2h_robot.sinks.registry import make_sink

    prof = _user_profile(tmp_path / "prof", "leap_right", tweak=True)  # shadows the shipped name
    sink = make_sink(f"record:{tmp_path / 'o.npz'}?hands={prof}")
    [(hand, loaded)] = sink_hand_profiles(sink)
    assert hand == "leap_right" and loaded.source_path == prof and loaded.velocity_cap_rad_s[0] == 3.0


def test_two_different_profiles_under_one_name_are_refused(tmp_path, capsys):
    other = _user_profile(tmp_path / "prof", "leap_right", tweak=True)
    same = _user_profile(tmp_path / "copy", "leap_right")  # the shipped text: the same profile
    with pytest.raises(ValueError, match="a different profile of the same name"):
        from b2h_robot.sinks.registry import make_sink

        make_sink(f"record:{tmp_path / 'o.npz'}?hands={other},leap_right")
    assert _run(tmp_path, "--sink", f"record:{tmp_path / 'o.npz'}?hands={same},leap_right") == 0
    capsys.readouterr()
    a, b = "mujoco:leap_right", f"record:{tmp_path / 'p.npz'}?hands={other}"
    pytest.importorskip("mujoco")
    assert _run(tmp_path, "--sink", a, "--sink", b) == 2
    err = capsys.readouterr().err
    assert a in err and b in err and "a different profile of the same name" in err
    assert not (tmp_path / "p.npz").exists()


def test_mujoco_takes_a_profile_path_with_its_leading_slash(tmp_path):
    pytest.importorskip("mujoco")
    from b2h_robot.sinks.mujoco import from_uri

    prof = _user_profile(tmp_path / "prof", "my_hand")
    assert prof.is_absolute()
    sink = from_uri(f"mujoco:{prof}")
    assert sink.hands == ("my_hand",) and sink.hand_profiles["my_hand"].source_path == prof
    rec = tmp_path / "rec.npz"
    assert _run(tmp_path, "--sink", f"mujoco:{prof}", "--sink", f"record:{rec}") == 0
    with np.load(rec) as z:
        assert "robot_my_hand" in z.files
