"""``b2h-robot hw``: servo bring-up tools (scan, ping, status, calibrate, set-id) and the virtual bus.

    b2h-robot hw scan --port /dev/ttyUSB0 --protocol dynamixel
    b2h-robot hw ping --port /dev/ttyUSB0 --hand leap_right
    b2h-robot hw status --port /dev/ttyUSB0 --hand leap_right
    b2h-robot hw calibrate --port /dev/ttyUSB0 --hand leap_right
    b2h-robot hw set-id --port /dev/ttyUSB0 --protocol feetech-scs --id 1 --new-id 5
    b2h-robot hw set-baud --port /dev/ttyUSB0 --protocol dynamixel --baud 57600 --id 3 --new-baud 4000000
    b2h-robot hw emulate --hand leap_right          # prints a pty path to use as --port
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
import time
from pathlib import Path

from b2h_robot.bus.family import FAMILIES, MAX_SERVO_ID, SERVO_PROTOCOLS

NAME = "hw"
HELP = "servo bring-up: scan, ping, status, calibrate, set-id; emulate a virtual bus"
DESCRIPTION = __doc__


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="hw_command", metavar="ACTION", required=True)

    def common(p: argparse.ArgumentParser, *, hand_required: bool = False, port: bool = True) -> None:
        if port:
            p.add_argument("--port", required=True, help="serial port (or a virtual bus path from 'hw emulate')")
        p.add_argument("--hand", required=hand_required, help="hand profile name or path (gives protocol, baud, IDs)")
        p.add_argument("--protocol", choices=SERVO_PROTOCOLS, help="bus protocol (default: the hand profile's)")
        p.add_argument("--baud", type=int,
                       help="baud rate (default: the hand profile's, else the protocol's factory baud)")
        p.add_argument("--latency-ms", type=float, default=16.0, help="USB adapter latency for timeouts (ms)")

    p = sub.add_parser("scan", help="find servos and their models across baud rates")
    common(p)
    p.add_argument("--bauds", help="comma-separated baud rates to try (default: the protocol's usual ones)")
    p.add_argument("--ids", help="IDs to look for, e.g. 0-20 or 1,3,7-9 (default: 0-20 on Feetech, pinged one by one; "
                   "Dynamixel pings all IDs at once and shows only these)")

    p = sub.add_parser("ping", help="ping servos and check their model numbers")
    common(p)
    p.add_argument("--id", type=int, nargs="*", dest="ids", help="IDs to ping (default: the profile's)")

    p = sub.add_parser("status", help="table of position, current/load, temperature, voltage, errors")
    common(p, hand_required=True)

    p = sub.add_parser("calibrate", help="record zero offsets and ranges to a file beside the profile (not EEPROM)")
    common(p, hand_required=True)
    p.add_argument("--out", help="calibration file (default: <profile>.calibration.toml beside the profile)")
    p.add_argument("--range-seconds", type=float, default=10.0, help="how long to sample while you move the joints")
    p.add_argument("--yes", action="store_true", help="do not wait for Enter (zero = the pose right now)")

    p = sub.add_parser("set-id", help="change one servo's ID (asks for confirmation)")
    common(p)
    p.add_argument("--id", type=int, required=True, dest="old_id")
    p.add_argument("--new-id", type=int, required=True)
    p.add_argument("--yes", action="store_true", help="skip the confirmation")

    p = sub.add_parser("set-baud", help="change one servo's baud rate (asks for confirmation)")
    common(p)
    p.add_argument("--id", type=int, required=True, dest="sid")
    p.add_argument("--new-baud", type=int, required=True)
    p.add_argument("--yes", action="store_true", help="skip the confirmation")

    p = sub.add_parser("emulate", help="run a virtual bus (pty) with emulated servos until Ctrl-C")
    common(p, port=False)
    p.add_argument("--seconds", type=float, help="stop after this long (default: run until Ctrl-C)")
    p.add_argument("--corrupt", type=float, default=0.0, help="probability of a corrupted reply")
    p.add_argument("--drop", type=float, default=0.0, help="probability of a dropped reply")
    p.add_argument("--latency-extra-ms", type=float, default=0.0, help="extra delay before each reply (ms)")


# ------------------------------------------------------------------------------------------ helpers
def _profile(args):
    if not args.hand:
        return None
    from b2h_robot.profiles import load_hand_profile

    return load_hand_profile(args.hand)


def _protocol(args, profile) -> str:
    """``--protocol``, else the profile's; a ValueError when neither names one or they disagree."""
    if profile is not None and profile.bus.protocol not in FAMILIES:  # "none": a hand of the simulator only
        raise ValueError(f"--hand {args.hand}: {profile.name} is a simulation-only profile (bus.protocol = "
                         f"{profile.bus.protocol!r}): it has no servo bus to talk to; give a servo hand's profile, or "
                         f"--protocol ({', '.join(SERVO_PROTOCOLS)}) without --hand")  # fmt: skip
    protocol = args.protocol or (profile.bus.protocol if profile else None)
    if protocol not in FAMILIES:
        raise ValueError(f"give --protocol ({', '.join(SERVO_PROTOCOLS)}) or --hand PROFILE")
    if profile is not None and profile.bus.protocol != protocol:
        raise ValueError(f"--protocol {protocol} does not match {profile.name}'s {profile.bus.protocol}")
    return protocol


def _protocol_baud(args, profile) -> tuple[str, int]:
    protocol = _protocol(args, profile)
    if args.baud is not None:
        _check_baud(args.baud, "--baud", protocol)
    baud = args.baud or (profile.bus.baud if profile else None) or FAMILIES[protocol].factory_baud
    return protocol, int(baud)


def _supported_bauds(protocol: str) -> list[int]:
    return sorted(FAMILIES[protocol].baud_codes.values())


def _check_baud(baud: int, option: str, protocol: str) -> None:
    """A ValueError naming ``option`` unless ``baud`` is one the protocol's baud rate register can be set to."""
    if baud not in FAMILIES[protocol].baud_codes.values():
        raise ValueError(f"{option} {baud} is not supported by {protocol}; choose from {_supported_bauds(protocol)}")


def _check_number(value: float, option: str, *, positive: bool = False, probability: bool = False) -> None:
    """A ValueError naming ``option`` unless ``value`` is finite and >= 0 (> 0 if ``positive``; <= 1 if
    ``probability``). NaN and infinity fail: they would hang a loop or a timeout, not be an error later."""
    if probability:
        if not 0.0 <= value <= 1.0:  # NaN fails too
            raise ValueError(f"{option} must be a probability in [0, 1], got {value}")
    elif not math.isfinite(value) or value < 0 or (positive and value == 0):
        raise ValueError(f"{option} must be a finite number {'> 0' if positive else '>= 0'}, got {value}")


def _check_servo_id(sid: int, option: str) -> None:
    if not 0 <= sid <= MAX_SERVO_ID:
        raise ValueError(f"{option} must be a servo ID in 0..{MAX_SERVO_ID}, got {sid}")


_NONE_HINT = ("check power and cable, and the baud (--baud, else the profile's bus.baud): "
              "'b2h-robot hw scan --port PORT --protocol P' finds servos at every usual baud")


def _ask(prompt: str, yes_does: str = "confirm") -> str | None:
    """The user's answer to ``prompt``; None, said on stderr, when stdin is closed (EOF: a script, a pipe,
    ``</dev/null``), which the callers take as "no"."""
    try:
        return input(prompt)
    except EOFError:
        print(flush=True)  # end the prompt's line
        print(f"b2h-robot hw: no answer on stdin; pass --yes to {yes_does}", file=sys.stderr)
        return None


def _port(args, protocol: str, baud: int):
    from b2h_robot.bus.port import make_port

    port = make_port(protocol, args.port, baud, retries=1, latency_ms=args.latency_ms)
    port.open()
    return port


def _model_name(number: int | None, protocol: str) -> str:
    from b2h_robot.bus.tables import model_by_number

    if number is None:
        return "-"
    m = model_by_number(number, protocol)
    return m.name if m else f"unknown ({number})"


def _table(rows: list[list[str]], header: list[str]) -> str:
    cols = [header, *rows]
    widths = [max(len(str(r[i])) for r in cols) for i in range(len(header))]
    lines = ["  ".join(str(v).rjust(w) for v, w in zip(r, widths, strict=True)) for r in cols]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


_ID_RANGE = re.compile(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?")


def _parse_ids(spec: str) -> list[int]:
    """``--ids``: comma-separated IDs and ascending ranges (``0-20``, ``1,3,7-9``)."""
    out: list[int] = []
    for part in spec.split(","):
        m = _ID_RANGE.fullmatch(part)
        if m is None:
            raise ValueError(f"--ids: {part.strip()!r} is not an ID range like 0-20")
        a = int(m.group(1))
        b = a if m.group(2) is None else int(m.group(2))
        if b < a:
            raise ValueError(f"--ids: {part.strip()!r} is an empty range; write the lower ID first ({b}-{a})")
        out.extend(range(a, b + 1))
    bad = [i for i in out if not 0 <= i <= MAX_SERVO_ID]
    if bad:
        raise ValueError(f"--ids: servo IDs must be in 0..{MAX_SERVO_ID}, got {bad}")
    return out


def _parse_bauds(spec: str, protocol: str) -> list[int]:
    """``--bauds``: comma-separated baud rates, each one the protocol supports."""
    out: list[int] = []
    for part in spec.split(","):
        try:
            baud = int(part)
        except ValueError:
            raise ValueError(f"--bauds: {part.strip()!r} is not a baud rate like 57600") from None
        _check_baud(baud, "--bauds", protocol)
        if baud not in out:
            out.append(baud)
    return out


# ------------------------------------------------------------------------------------------ actions
def _scan(args) -> int:
    from b2h_robot.bus.port import PortLost

    profile = _profile(args)
    protocol = _protocol(args, profile)
    bauds = _parse_bauds(args.bauds, protocol) if args.bauds is not None else list(FAMILIES[protocol].scan_bauds)
    if args.baud is not None:
        _check_baud(args.baud, "--baud", protocol)
        bauds = [args.baud]
    ids = _parse_ids(args.ids if args.ids is not None else "0-20")
    rows = []
    for baud in bauds:
        try:
            port = _port(args, protocol, baud)
        except PortLost as e:
            print(f"b2h-robot hw: {e}", file=sys.stderr)
            return 1
        try:
            others = 0
            if FAMILIES[protocol].has_broadcast_ping:  # every servo answers; --ids, when given, picks those shown
                found = {i: (m, fw) for i, (m, fw) in port.broadcast_ping().items()}
                if args.ids is not None:
                    others = len([i for i in found if i not in ids])
                    found = {i: v for i, v in found.items() if i in ids}
            else:
                found = {}
                many = len(ids) > 30  # about 70 ms an absent ID at the default latency: say what is going on
                if many:
                    print(f"{baud:>9} baud: pinging {len(ids)} IDs one by one...", file=sys.stderr, flush=True)
                for k, sid in enumerate(ids):
                    if many and k and k % 50 == 0:
                        print(f"{'':>9}       ... {k} of {len(ids)} IDs, {len(found)} servo(s) so far", file=sys.stderr,
                              flush=True)  # fmt: skip
                    number = port.ping(sid)
                    if number is not None:
                        found[sid] = (number, None)
        finally:
            port.close()
        for sid in sorted(found):
            number, fw = found[sid]
            fw_s = "-" if fw is None else str(fw)
            rows.append([str(baud), str(sid), _model_name(number, protocol), str(number), fw_s])
        more = f" (and {others} outside --ids)" if others else ""
        print(f"{baud:>9} baud: {len(found)} servo(s){more}", file=sys.stderr)
    if rows:
        print(_table(rows, ["baud", "id", "model", "model_number", "firmware"]))
    else:
        print("no servos found", file=sys.stderr)
    return 0 if rows else 1


def _ping(args) -> int:
    profile = _profile(args)
    protocol, baud = _protocol_baud(args, profile)
    expected = {a.id: a.model.upper() for a in profile.actuators} if profile else {}
    ids = args.ids or sorted(expected)
    if not ids:
        raise ValueError("give --id N [N ...] or --hand PROFILE")
    bad = [i for i in ids if not 0 <= i <= MAX_SERVO_ID]
    if bad:
        raise ValueError(f"--id must be a servo ID in 0..{MAX_SERVO_ID}, got {bad}")
    port = _port(args, protocol, baud)
    rows, ok = [], True
    try:
        for sid in ids:
            number = port.ping(sid)
            name = _model_name(number, protocol)
            verdict = "ok"
            if number is None:
                verdict, ok = "NO REPLY", False
            elif sid in expected and name != expected[sid]:
                verdict, ok = f"MISMATCH (profile: {expected[sid]})", False
            rows.append([str(sid), name, verdict])
    finally:
        port.close()
    print(_table(rows, ["id", "model", "result"]))
    if all(r[2] == "NO REPLY" for r in rows):
        print(f"b2h-robot hw: no servo answers at {baud} baud ({protocol}); {_NONE_HINT}", file=sys.stderr)
    return 0 if ok else 1


def _status(args) -> int:
    from b2h_robot.bus.tables import model_by_name

    profile = _profile(args)
    protocol, baud = _protocol_baud(args, profile)
    fam = FAMILIES[protocol]
    port = _port(args, protocol, baud)
    rows = []
    ticks = []
    try:
        for a in profile.actuators:
            m = model_by_name(a.model)
            if port.ping(a.id) is None:
                rows.append([str(a.id), m.name, "NO REPLY", "", "", "", "", "", ""])  # + limits, inserted below
                ticks.append(None)
                continue
            pos = port.read(a.id, m, "present_position")
            ticks.append(pos)
            temp = port.read(a.id, m, "present_temperature")
            torque = port.read(a.id, m, "torque_enable")
            if fam.load_register is None:
                cur = f"{port.read(a.id, m, fam.current_register)} mA"
            else:  # permille of the maximum torque, shown in %
                cur = f"{port.read(a.id, m, fam.load_register) / 10.0:.1f} %"
            volt = fam.voltage_v(port.read(a.id, m, fam.voltage_register))
            if fam.hardware_error_register is not None:
                bits = port.read(a.id, m, fam.hardware_error_register)
            else:  # the error bits ride on every status packet
                _data, err = port.read_raw(a.id, m.table["status"].address, 1)
                bits = fam.status_error_bits(err)
            names = fam.error_names(bits)
            rows.append([str(a.id), m.name, str(pos), "", cur, f"{temp} C", f"{volt:.1f} V", "on" if torque else "off",
                         ",".join(names) or "-"])  # fmt: skip
    finally:
        port.close()
    import numpy as np

    from b2h_robot.bus.limits import placements

    if all(t is not None for t in ticks):
        q = profile.joints_from_ticks(np.array(ticks))
        ang = profile.actuator_angles_rad(q)
        for r, v in zip(rows, ang, strict=True):
            r[3] = f"{v:+.3f}"
    # where each servo is against its limits (a silent servo counts as at its zero for its partners)
    known = [a.zero_ticks if t is None else t for a, t in zip(profile.actuators, ticks, strict=True)]
    outside = []
    for r, t, pl in zip(rows, ticks, placements(profile, known), strict=True):
        r.insert(4, f"{pl.lo_ticks}..{pl.hi_ticks}")
        if t is None:
            r.insert(5, "-")
        elif pl.inside:
            r.insert(5, "inside")
        else:
            outside.append(pl)
            how = f"{pl.outside_ticks} ticks" if pl.outside_ticks else f"{pl.joint}; its ticks inside"
            r.insert(5, f"OUT {np.degrees(pl.outside_rad):.1f} deg {pl.side} ({how})")
    print(f"{profile.name} on {args.port} ({protocol}, {baud} baud)")
    print(_table(rows, ["id", "model", "ticks", "angle_rad", "limits_ticks", "limits", "current/load", "temp",
                        "voltage", "torque", "errors"]))  # fmt: skip
    tol = profile.open_tolerance_rad
    for pl in outside:
        verdict = "the sink eases it in" if pl.outside_rad <= tol else "the sink refuses to turn torque on"
        print(f"{pl.describe()}: {verdict} (tolerance {np.degrees(tol):.1f} deg; docs/bringup.md)")
    if all(t is None for t in ticks):
        print(f"b2h-robot hw: no servo answers at {baud} baud ({protocol}); {_NONE_HINT}", file=sys.stderr)
    return 0 if all(t is not None for t in ticks) else 1


def calibration_path(profile) -> Path:
    return Path(profile.source_path).with_name(f"{profile.name}.calibration.toml")


def _calibration_out(args, profile, made) -> Path:
    """Where the calibration goes, checked now: a path that cannot be written would lose the recorded range.  The
    folders made for it are noted in ``made`` (a :class:`~b2h_robot.common.paths.CreatedFolders`)."""
    if args.out is not None:  # an empty --out is refused, not taken for the default
        if args.out.strip():  # never over the profile it reads (the hand would no longer load)
            from b2h_robot.common.paths import refuse_overwriting_inputs

            refuse_overwriting_inputs([("--out", args.out)], [(f"--hand {args.hand}'s profile", profile.source_path)])
            _refuse_a_hand_profile(args.out, "--out", profile)
        return made.check_output_path(args.out, "--out")
    what = f"the calibration file beside {profile.name}'s profile (give --out FILE)"
    _refuse_a_hand_profile(calibration_path(profile), what, profile)
    return made.check_output_path(calibration_path(profile), what)


def _refuse_a_hand_profile(path, what: str, profile) -> None:
    """A ValueError naming ``path`` when it is an existing hand profile (a TOML file with a ``[hand]`` table naming
    a hand: ``hw/leap_left.toml``, a copy of the profile being calibrated): the calibration would replace it, and the
    hand would no longer load.  A file that is not TOML, or TOML without ``[hand] name``, is not one."""
    import tomllib

    p = Path(path)
    try:
        if not p.is_file():
            return
        with open(p, "rb") as f:
            doc = tomllib.load(f)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return  # not readable as TOML: not a profile (an earlier calibration is kept as .bak anyway)
    hand = doc.get("hand")
    name = hand.get("name") if isinstance(hand, dict) else None
    if not isinstance(name, str):
        return
    whose = f"the hand profile of another hand, {name!r}" if name != profile.name else \
        f"a copy of {profile.name}'s hand profile"  # fmt: skip
    raise ValueError(f"{what}: {p} is {whose} (hand.name = {name!r}), not a calibration file; "
                     "writing the calibration would replace it: give another path")


def _calibrate(args) -> int:
    """``hw calibrate``; a calibration that is not written (a bus that fails, a servo that does not answer, the user
    stopping it) leaves no empty folder that ``--out`` made."""
    from b2h_robot.common.paths import CreatedFolders

    made = CreatedFolders()
    with made.removed_on_failure():
        rc = _calibrate_into(args, made)
    if rc != 0:
        made.remove_if_empty()
    return rc


def _calibrate_into(args, made) -> int:
    from b2h_robot.bus.port import BusError
    from b2h_robot.bus.tables import model_by_name

    _check_number(args.range_seconds, "--range-seconds", positive=True)
    profile = _profile(args)
    protocol, baud = _protocol_baud(args, profile)
    out = _calibration_out(args, profile, made)
    port = _port(args, protocol, baud)
    models = [model_by_name(a.model) for a in profile.actuators]
    ids = [a.id for a in profile.actuators]
    try:
        wrong = []  # every servo is pinged and its model checked before torque goes off on any
        for sid, m in zip(ids, models, strict=True):
            number = port.ping(sid)
            if number is None:
                print(f"b2h-robot hw: servo {sid} does not answer at {baud} baud ({protocol}); {_NONE_HINT}",
                      file=sys.stderr)  # fmt: skip
                return 1
            if number != m.number:
                wrong.append(f"servo {sid} reports model number {number} ({_model_name(number, protocol)}), but "
                             f"{profile.name} says {m.name} ({m.number})")  # fmt: skip
        if wrong:
            print(f"b2h-robot hw: refusing to calibrate: {'; '.join(wrong)}. Wrong --hand, or a servo of another model "
                  f"on the bus: check with 'b2h-robot hw ping --port PORT --hand {profile.name}'", file=sys.stderr)
            return 1
        for sid, m in zip(ids, models, strict=True):
            port.write(sid, m, "torque_enable", 0)
        print(f"Torque is off on {profile.name}. Put the hand in its zero pose (fingers straight, "
              "see docs/bringup.md).", file=sys.stderr)  # fmt: skip
        if not args.yes and _ask("Press Enter to record the zero pose... ", "record it without waiting") is None:
            return 1
        zero = [port.read(s, m, "present_position") for s, m in zip(ids, models, strict=True)]
        print(f"Now move every joint through its full range for {args.range_seconds:g} s.", file=sys.stderr)
        lo, hi = list(zero), list(zero)
        t_start = time.monotonic()
        t_end = t_start + args.range_seconds
        next_note = t_start + 1.0  # once a second: how long is left and how many servos have moved (stderr)
        samples = 0
        lost = None  # the bus went during the recording: what was recorded is printed, not thrown away
        try:
            while True:
                pos_reg = models[0].table["present_position"]
                replies = port.read_block(ids, pos_reg.address, pos_reg.size)
                for k, sid in enumerate(ids):
                    r = replies[sid]
                    if r.data is not None:
                        v = port.decode(models[k].table["present_position"], r.data)
                        lo[k], hi[k] = min(lo[k], v), max(hi[k], v)
                samples += 1
                now = time.monotonic()
                if now >= t_end:
                    break
                if now >= next_note:
                    moved = sum(a != b for a, b in zip(lo, hi, strict=True))
                    print(f"  {now - t_start:.0f} of {args.range_seconds:g} s: {moved} of {len(ids)} servos moved "
                          "so far", file=sys.stderr, flush=True)  # fmt: skip
                    next_note += 1.0
                time.sleep(0.02)
        except BusError as e:
            lost, t_lost = e, time.monotonic() - t_start
    finally:
        port.close()
    lines = [
        f"# Calibration of {profile.name}, recorded by 'b2h-robot hw calibrate' on "
        f"{time.strftime('%Y-%m-%d %H:%M:%S')} from {args.port} ({samples} samples).",
        "# zero_ticks: the servo's ticks in the zero pose; min/max_ticks: the range seen while moving the joints.",
        "# Nothing was written to the servos' EEPROM. Copy the values into the profile to use them.",
        f'profile = "{profile.name}"',
        "",
    ]
    if lost is not None:
        lines.insert(3, f"# INCOMPLETE: the bus was lost after {t_lost:.1f} of {args.range_seconds:g} s: the ranges "
                        "are those recorded until then.")  # fmt: skip
    still = [sid for sid, a, b in zip(ids, lo, hi, strict=True) if a == b]
    if still:  # their min/max_ticks are the zero pose's: no range was recorded for them
        note = (f"servo(s) {still} did not move during the {args.range_seconds:g} s of recording: their min_ticks = "
                "max_ticks = zero_ticks, no range; move every joint through its full range and record again")
        lines.insert(3, f"# WARNING: {note}.")
        print(f"warning: {note}", file=sys.stderr)
    for sid, z, a, b in zip(ids, zero, lo, hi, strict=True):
        lines += ["[[actuators]]", f"id = {sid}", f"zero_ticks = {z}", f"min_ticks = {a}", f"max_ticks = {b}", ""]
    text = "\n".join(lines)
    if lost is not None:
        print(text)
        print(f"b2h-robot hw: {lost}; after {t_lost:.1f} of {args.range_seconds:g} s, the "
              f"calibration was not written to {out}: the zero pose and the ranges recorded so far are printed above",
              file=sys.stderr)  # fmt: skip
        return 1
    try:
        kept = _write_keeping_previous(out, text)
    except OSError as e:  # checked before, but a disk can fill or a folder go: keep what was recorded
        print(text)
        print(f"b2h-robot hw: cannot write {out} ({e.strerror or e}); the calibration is printed above",
              file=sys.stderr)  # fmt: skip
        return 1
    print(f"wrote {out}" + (f" (the file that was there is kept as {kept})" if kept else ""))
    return 0


def _write_keeping_previous(out: Path, text: str) -> Path | None:
    """Write ``text`` to ``out`` whole or not at all (through ``out``.tmp, renamed over it); a file already at
    ``out`` (an earlier calibration, perhaps the good one) is moved to ``out``.bak first, which is returned.  On an
    OSError nothing at ``out`` has changed and no .tmp is left."""
    import os

    out = Path(out)
    tmp = out.with_name(out.name + ".tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        kept = None
        if out.exists():
            kept = out.with_name(out.name + ".bak")
            os.replace(out, kept)
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return kept


def _confirmed(args, question: str) -> bool:
    """``--yes``, or the user answers y/yes to ``question``; otherwise prints "cancelled" (or, at EOF on stdin,
    that no answer came)."""
    if args.yes:
        return True
    answer = _ask(f"{question} [y/N] ")
    if answer is None:
        return False
    if answer.strip().lower() in ("y", "yes"):
        return True
    print("cancelled", file=sys.stderr)
    return False


class _EepromLock:
    """The EEPROM lock of one Feetech servo while ``set-id`` / ``set-baud`` has it open (Dynamixel has none).

    Opened, it must be closed again on every path where the servo can still be reached: a servo left unlocked
    keeps every later EEPROM write over a power cycle (a stray write from another tool, a bad packet).  When a
    step fails, :meth:`close_somewhere` tries each (baud, ID) the servo may answer at now, in order."""

    def __init__(self, args, protocol: str, model, number: int):
        self.args, self.protocol, self.model, self.number = args, protocol, model, number
        self.fam = FAMILIES[protocol]
        self.open = False

    def unlock(self, port, sid: int) -> None:
        self.open = self.fam.lock_register is not None  # set first: a lost reply may still have opened it
        self.fam.unlock_eeprom(port, sid, self.model)

    def lock(self, port, sid: int) -> None:
        self.fam.lock_eeprom(port, sid, self.model)
        self.open = False

    def close_somewhere(self, where: list[tuple[int, int, str]]) -> str:
        """Close the lock at the first ``(baud, id, what)`` where the servo answers; what was done, for a message."""
        from b2h_robot.bus.port import BusError

        for baud, sid, what in where:
            try:
                port = _port(self.args, self.protocol, baud)
            except BusError:
                continue
            try:
                if port.ping(sid) == self.number:
                    self.lock(port, sid)
                    return f"servo {what}; its EEPROM lock ({self.fam.lock_register}) is closed again"
            except BusError:
                pass
            finally:
                port.close()
        tried = " nor ".join(f"as ID {sid} at {baud} baud" for baud, sid, _what in where)
        return (f"the servo answers neither {tried}: its EEPROM lock ({self.fam.lock_register}) may be open until "
                "it is power-cycled (switch its power off and on before anything else writes to it)")


def _with_lock_closed(lock: _EepromLock, where: list[tuple[int, int, str]], steps) -> int:
    """``steps()``, closing ``lock`` again wherever the servo answers when it fails with the lock open (a BusError
    then names what was done with the lock; on any other way out, KeyboardInterrupt included, it is said on
    stderr)."""
    from b2h_robot.bus.port import BusError

    told = False
    try:
        return steps()
    except BusError as e:
        if not lock.open:
            raise
        told = True
        raise BusError(f"{e}; {lock.close_somewhere(where)}") from None
    finally:
        if lock.open and not told:
            print(f"b2h-robot hw: {lock.close_somewhere(where)}", file=sys.stderr)


def _set_id(args) -> int:
    from b2h_robot.bus.port import BusError
    from b2h_robot.bus.tables import model_by_number

    _check_servo_id(args.old_id, "--id")
    _check_servo_id(args.new_id, "--new-id")
    if args.new_id == args.old_id:
        raise ValueError(f"--new-id {args.new_id} is the servo's ID already (--id); nothing to change")
    profile = _profile(args)
    protocol, baud = _protocol_baud(args, profile)
    if profile is not None:  # a servo at an ID outside the profile would never be driven by the node
        ids = sorted(a.id for a in profile.actuators)
        if args.new_id not in ids:
            raise ValueError(f"--new-id {args.new_id} is not one of the servo IDs of --hand {args.hand} ({ids}); "
                             "give one of them, or leave --hand out")  # fmt: skip
    port = _port(args, protocol, baud)
    try:
        number = port.ping(args.old_id)
        if number is None:
            print(f"b2h-robot hw: no servo answers at ID {args.old_id} ({baud} baud)", file=sys.stderr)
            return 1
        if port.ping(args.new_id) is not None:
            print(f"b2h-robot hw: ID {args.new_id} is already taken on this bus", file=sys.stderr)
            return 1
        model = model_by_number(number, protocol)
        if model is None:
            print(f"b2h-robot hw: unknown model number {number}", file=sys.stderr)
            return 1
        if not _confirmed(args, f"Change {model.name} ID {args.old_id} -> {args.new_id} on {args.port}?"):
            return 1
    finally:
        port.close()
    lock = _EepromLock(args, protocol, model, number)
    where = [(baud, args.new_id, f"{args.old_id} answers at its new ID {args.new_id}"),
             (baud, args.old_id, f"{args.old_id} still answers at ID {args.old_id} (the change did not take)")]

    def steps() -> int:
        port = _port(args, protocol, baud)
        try:
            port.write(args.old_id, model, "torque_enable", 0)
            lock.unlock(port, args.old_id)
            port.write(args.old_id, model, "id", args.new_id)
            if port.ping(args.new_id) != number:
                raise BusError(f"{args.port}: servo {args.old_id} does not answer at ID {args.new_id} after the "
                               "change")  # fmt: skip
            lock.lock(port, args.new_id)  # the servo answers at its new ID from now on
        finally:
            port.close()
        return 0

    _with_lock_closed(lock, where, steps)
    print(f"ID {args.old_id} -> {args.new_id} done ({model.name})")
    return 0


def _set_baud(args) -> int:
    from b2h_robot.bus.port import BusError
    from b2h_robot.bus.tables import model_by_number

    _check_servo_id(args.sid, "--id")
    profile = _profile(args)
    protocol, baud = _protocol_baud(args, profile)
    fam = FAMILIES[protocol]
    codes = {b: c for c, b in fam.baud_codes.items()}
    _check_baud(args.new_baud, "--new-baud", protocol)
    if args.new_baud == baud:
        raise ValueError(f"--new-baud {args.new_baud} is the baud the servo is reached at already (--baud or the "
                         "profile's); nothing to change")  # fmt: skip
    port = _port(args, protocol, baud)
    try:
        number = port.ping(args.sid)
        model = None if number is None else model_by_number(number, protocol)
        if model is None:
            print(f"b2h-robot hw: no known servo answers at ID {args.sid} ({baud} baud)", file=sys.stderr)
            return 1
        if not _confirmed(args, f"Change {model.name} ID {args.sid} from {baud} to {args.new_baud} baud?"):
            return 1
    finally:
        port.close()
    lock = _EepromLock(args, protocol, model, number)
    # the servo switches after its reply to the write: the lock is closed at the new baud, else at the old one
    where = [(args.new_baud, args.sid, f"{args.sid} answers at {args.new_baud} baud now"),
             (baud, args.sid, f"{args.sid} still answers at {baud} baud (the change did not take)")]

    def steps() -> int:
        port = _port(args, protocol, baud)
        try:
            port.write(args.sid, model, "torque_enable", 0)
            lock.unlock(port, args.sid)
            port.write(args.sid, model, "baud_rate", codes[args.new_baud])  # the servo switches after its reply
        finally:
            port.close()
        port = _port(args, protocol, args.new_baud)
        try:
            if port.ping(args.sid) != number:
                raise BusError(f"{args.port}: servo {args.sid} does not answer at {args.new_baud} baud after the "
                               "change")  # fmt: skip
            lock.lock(port, args.sid)
        finally:
            port.close()
        return 0

    _with_lock_closed(lock, where, steps)
    print(f"servo {args.sid}: {baud} -> {args.new_baud} baud done ({model.name})")
    return 0


def _emulate(args) -> int:
    from b2h_robot.testing import EmulatedServo, Faults, emulator_for_profile, make_emulator

    if args.seconds is not None and not args.seconds > 0:  # NaN fails too
        raise ValueError(f"--seconds must be > 0, got {args.seconds}")
    _check_number(args.corrupt, "--corrupt", probability=True)
    _check_number(args.drop, "--drop", probability=True)
    _check_number(args.latency_extra_ms, "--latency-extra-ms")
    profile = _profile(args)
    # --protocol must agree with the profile's bus.protocol; --baud must be one the family's baud rate register
    # can be set to (both refused naming the option); the servos are then configured for that baud and, like
    # real ones, answer only a port opened at it
    protocol, baud = _protocol_baud(args, profile)
    faults = Faults(corrupt_prob=args.corrupt, drop_prob=args.drop, latency_s=args.latency_extra_ms / 1000.0)
    if profile is not None:
        if baud != profile.bus.baud:
            profile = dataclasses.replace(profile, bus=dataclasses.replace(profile.bus, baud=baud))
        emu = emulator_for_profile(profile, faults=faults)
    else:
        fam = FAMILIES[protocol]
        code = {b: c for c, b in fam.baud_codes.items()}[baud]
        emu = make_emulator(protocol, [EmulatedServo(1, fam.example_model, baud_code=code)], faults)
    # SIGTERM / SIGHUP (kill, a closed terminal, a test's terminate()) stop it like Ctrl-C: the pty's folder is
    # removed and the counts printed; Python's default would die at once and leave /tmp/b2h-vbus-* behind.  SIGINT
    # is set too: a shell started it in the background (``... &``) with SIGINT ignored, and "Ctrl-C to stop" would
    # not stop it
    import signal

    from b2h_robot.common.signals import signals_interrupt

    with signals_interrupt(signal.SIGTERM, signal.SIGHUP, signal.SIGINT):  # restored after (main() called in-process)
        return _emulate_until_stopped(args, emu, baud)


def _emulate_until_stopped(args, emu, baud: int) -> int:
    from b2h_robot.testing import VirtualBus

    with VirtualBus(emu) as vb:
        ids = [s.id for s in emu.servos]
        try:  # a signal right after the path is printed (a script that reads it and stops us) stops it cleanly too
            print(vb.path, flush=True)
            print(f"emulating {len(ids)} x {emu.servos[0].model.name} ({emu.protocol}) at {baud} baud, IDs {ids}; "
                  "Ctrl-C to stop", file=sys.stderr, flush=True)  # fmt: skip
            t_end = None if args.seconds is None else time.monotonic() + args.seconds
            while t_end is None or time.monotonic() < t_end:
                time.sleep(0.05)
        except KeyboardInterrupt:
            pass
        st = emu.stats
        print(f"instructions: {dict(st.instructions)}; bytes in {st.bytes_in}, out {st.bytes_out}", file=sys.stderr)
    return 0


def run(args) -> int:
    from b2h_robot.bus.port import BusError

    actions = {"scan": _scan, "ping": _ping, "status": _status, "calibrate": _calibrate, "set-id": _set_id,
               "set-baud": _set_baud, "emulate": _emulate}  # fmt: skip
    _check_number(args.latency_ms, "--latency-ms")  # every action has it; checked before any port opens
    try:
        return actions[args.hw_command](args)
    except BusError as e:
        print(f"b2h-robot hw: {e}", file=sys.stderr)
        return 1
