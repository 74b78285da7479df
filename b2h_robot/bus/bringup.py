"""Bring-up checks and engaging servos: the part of :class:`~b2h_robot.bus.hand_bus.HandBus` that decides
whether a hand is fit to move and gets each servo under torque without a goal outside its limits.

Checks before any torque is on, each with its own message naming the servos and what to do
(``docs/bringup.md``): model numbers, firmware (when the profile pins it), garbled replies (two servos on
one ID), input voltage against each servo's own limits, and where each servo is against its joint limits
(:mod:`b2h_robot.bus.limits`).  Engaging a servo (at open, after a reboot, a reconnect, a revival): hold
it exactly where it is when it reads inside its limits; ease it in with its own speed limit when it is
outside by less than the profile's ``open_tolerance_rad`` (or the ramp option is on); refuse (at open)
or keep it torque-off (later) when it is further out.  The rate limiter restarts from where it is.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from b2h_robot.bus.limits import Placement, placements
from b2h_robot.bus.port import BusError, CommError

log = logging.getLogger("b2h_robot.node.bus")

#: Dynamixel X profile velocity unit: 0.229 rev/min, in rad/s.
DXL_PROFILE_VELOCITY_RAD_S = 0.229 * 2 * np.pi / 60.0


class BringUpError(BusError):
    """The hand is not fit to be engaged; the message names the servos, what is wrong and what to do."""


class ModelMismatchError(BringUpError):
    """A servo answered with another model number than the profile says."""


class FirmwareMismatchError(BringUpError):
    """A servo reports another firmware version than the profile's ``firmware_version``."""


class GarbledRepliesError(BringUpError):
    """A servo's replies keep failing their CRC / checksum: most likely two servos share its ID."""


class VoltageError(BringUpError):
    """A servo's input voltage is outside its own voltage limits."""


class OutOfLimitsError(BringUpError):
    """Servos read positions outside their joint limits by more than the profile's tolerance."""


class BringUp:
    """Mixin of :class:`~b2h_robot.bus.hand_bus.HandBus` (which provides the attributes used here)."""

    def _where(self) -> str:
        return f"{self.profile.name} on {self.path}"

    def _names(self, i: int) -> str:
        return f"servo {self.ids[i]} ({', '.join(self.profile.joint_names[j] for j in self._act_joints[i])})"

    def _ping_all(self, first: bool) -> list[int]:
        """Ping every servo, check model numbers; returns the indices of those that answer."""
        missing, garbled, wrong = [], [], []
        for i, (a, m) in enumerate(zip(self.profile.actuators, self.models, strict=True)):
            corrupt0 = self.port.counters.corrupt
            number = self.port.ping(a.id)
            if number is None:
                missing.append(a.id)
                if self.port.counters.corrupt > corrupt0:
                    garbled.append(a.id)
                self.motors[i].silent = True
                continue
            if number != m.number:
                wrong.append(f"servo {a.id} reports model number {number}, but profile {self.profile.name} expects "
                             f"{m.name} ({m.number})")  # fmt: skip
            self.motors[i].silent = False
            self.motors[i].misses = 0
        if wrong:
            raise ModelMismatchError(f"{self.path}: " + "; ".join(wrong) + ". Wrong profile, or a servo of another "
                                     "model on the bus: check with 'b2h-robot hw ping --port PORT --hand "
                                     f"{self.profile.name}'")  # fmt: skip
        if garbled:
            raise GarbledRepliesError(
                f"{self.path}: servos {garbled} answer only with garbled replies (bad CRC / checksum) at "
                f"{self.baud} baud while others answer cleanly: two servos probably share each of these IDs. "
                "Connect the servos one at a time and give each its own ID with 'b2h-robot hw set-id'")
        if missing and (first and not self.options.allow_missing):
            raise BusError(f"{self.path}: servos {missing} of {self.profile.name} do not answer at {self.baud} baud "
                           f"(found {[i for i in self.ids if i not in missing]}); check power, cabling, IDs and "
                           f"baud with 'b2h-robot hw scan'")  # fmt: skip
        for sid in missing:
            log.warning("%s: servo %d does not answer; continuing without it", self.path, sid)
        return [i for i, st in enumerate(self.motors) if not st.silent]

    def _check_firmware(self, present: list[int]) -> None:
        reg = self.family.firmware_register
        wrong, fw_all = [], []
        for i in present:
            fw = self.port.read(self.ids[i], self.models[i], reg)
            fw_all.append(fw)
            want = self.profile.actuators[i].firmware_version
            if want is not None and fw != want:
                wrong.append(f"servo {self.ids[i]} has firmware {fw}, the profile says {want}")
        if wrong:
            raise FirmwareMismatchError(
                f"{self.path}: " + "; ".join(wrong) + f" ({reg}). Update the servos' firmware with the vendor's "
                "tool (Dynamixel Wizard, FD.exe), or change or remove 'firmware_version' in "
                f"{self.profile.source_path.name} if the other firmware is known to work")  # fmt: skip
        if self.family.fast_sync_read_min_firmware is not None:
            fw_ok = all(self.port.firmware_has_fast_sync_read(fw) for fw in fw_all)
            opt = self.options.fast_sync_read
            self.port.fast_ok = fw_ok if opt is None else (opt and fw_ok)

    def _check_replies(self, present: list[int], attempts: int = 4) -> None:
        """Each servo's state block, read on its own a few times: a servo whose replies keep failing their
        CRC / checksum while it does answer is, almost always, two servos on one ID talking at once."""
        start, length = self._block["span"]
        garbled = []
        for i in present:
            sid = self.ids[i]
            corrupt = clean = 0
            for _ in range(attempts):
                c0 = self.port.counters.corrupt
                try:
                    data, _err = self.port.read_raw(sid, start, length, retries=0)
                except CommError:
                    corrupt += self.port.counters.corrupt > c0
                    continue
                clean += 1
                self.motors[i].voltage_v = self._decode_block(i, data)["voltage_v"]
                if clean >= 2:
                    break
            if corrupt >= attempts - 1:
                garbled.append(f"servo {sid}: {corrupt} of {corrupt + clean} replies garbled")
        if garbled:
            raise GarbledRepliesError(
                f"{self.path}: " + "; ".join(garbled) + " while the other servos answer cleanly: two servos "
                "probably answer on each of these IDs (their replies collide on the wire). Connect the servos "
                "one at a time, 'b2h-robot hw scan' each, and give every servo its own ID with "
                "'b2h-robot hw set-id'")  # fmt: skip

    def _read_regs(self, i: int, names: tuple[str, ...]) -> dict[str, int]:
        """Several registers of one servo in one Read (they must be close together)."""
        regs = [self.table[n] for n in names]
        start = min(r.address for r in regs)
        data, _err = self.port.read_raw(self.ids[i], start, max(r.address + r.size for r in regs) - start)
        return {r.name: self.port.decode(r, data, r.address - start) for r in regs}

    def _check_voltage(self, present: list[int]) -> None:
        fam = self.family
        vreg = fam.voltage_register
        bad = []
        for i in present:
            st = self.motors[i]
            if st.voltage_v is None:
                continue
            for attempt in range(2):  # an out-of-range reading is confirmed by a second read of everything
                v = self._read_regs(i, ("min_voltage_limit", "max_voltage_limit"))
                lo, hi = fam.voltage_v(v["min_voltage_limit"]), fam.voltage_v(v["max_voltage_limit"])
                if attempt:
                    st.voltage_v = fam.voltage_v(self.port.read(self.ids[i], self.models[i], vreg))
                if lo <= st.voltage_v <= hi:
                    break
            else:
                bad.append(f"servo {self.ids[i]} reads {st.voltage_v:.1f} V, outside its {lo:.1f}..{hi:.1f} V")
        if bad:
            raise VoltageError(
                f"{self.path}: input voltage out of range before torque on: " + "; ".join(bad) + ". Check the "
                "supply voltage and its current capacity, the power cable and connectors (a half-connected "
                "hand browns out); the range is each servo's min/max voltage limit register")  # fmt: skip

    # ------------------------------------------------------------------ engaging servos
    def _read_positions(self, idx: list[int]) -> dict[int, int]:
        replies = self.port.read_block([self.ids[i] for i in idx], *self._block["span"])
        out = {}
        for i in idx:
            r = replies.get(self.ids[i])
            if r is None or r.data is None:
                out[i] = int(self.port.read(self.ids[i], self.models[i], "present_position"))
            else:
                out[i] = int(self._decode_block(i, r.data)["position_ticks"])
        return out

    def _known_ticks(self, fresh: dict[int, int]) -> np.ndarray:
        """Fresh readings where given, else the last goal / reading / zero of each servo."""
        out = []
        for i, (st, a) in enumerate(zip(self.motors, self.profile.actuators, strict=True)):
            if i in fresh:
                out.append(fresh[i])
            else:
                out.append(next(v for v in (st.goal_ticks, st.position_ticks, a.zero_ticks) if v is not None))
        return np.array(out, dtype=np.int64)

    def _speed_register(self) -> tuple[str, float]:
        """The servo-side speed limit register and its unit in rad/s of the servo shaft."""
        if "profile_velocity" in self.table:  # Dynamixel X: 0.229 rev/min per unit
            return "profile_velocity", DXL_PROFILE_VELOCITY_RAD_S
        # Feetech STS/SCS goal speed: steps per second (STS: 1 step/s = 0.0146 rev/min at 4096 steps)
        return "goal_velocity", 2 * np.pi / self.profile.actuators[0].ticks_per_turn

    def _speed_default(self, i: int) -> int:
        name, _unit = self._speed_register()
        return int(self.profile.actuators[i].registers.get(name, self.table[name].default))

    def _engage(self, idx: list[int], *, refuse: bool) -> None:
        """Hold every servo in ``idx`` where it is (or ease it into range), then torque on.

        ``refuse``: a servo further outside its limits than the profile's tolerance raises
        :class:`OutOfLimitsError` (at open); otherwise (reboot, reconnect, revival) it stays torque-off
        and is reported, and the others are engaged.  ``options.out_of_limits == "ramp"`` eases it in.
        """
        idx = sorted({k for i in idx for k in self._group_of[i] if not self.motors[k].silent})
        if not idx:
            return
        p, opt = self.profile, self.options
        fresh = self._read_positions(idx)
        for i, t in fresh.items():
            self.motors[i].position_ticks = t
        ticks = self._known_ticks(fresh)
        where = placements(p, ticks, self._tick_lo, self._tick_hi)
        tol = p.open_tolerance_rad
        for i in idx:
            self.motors[i].outside_rad = where[i].outside_rad
            self.motors[i].held_off = None
        far = [i for i in idx if where[i].outside_rad > tol]
        same = self._same_value_note(idx, fresh)
        if same and not far:
            log.warning("%s", same)
        if far and opt.out_of_limits == "refuse":
            msg = self._out_of_limits_message([where[i] for i in far], same)
            if refuse:
                raise OutOfLimitsError(msg)
            log.error("%s", msg)
            off = sorted({k for i in far for k in self._group_of[i]})
            for k in off:
                self.motors[k].held_off = f"outside its limits by {np.degrees(where[k].outside_rad):.1f} deg"
                self.motors[k].ramp_target_ticks = None
                self.counters.held_off += 1
            self.port.sync_write(self.table, "torque_enable", {self.ids[k]: 0 for k in off})
            idx = [i for i in idx if i not in off]
            if not idx:
                return
        q_meas = p.joints_from_ticks(ticks)
        outside = {k for k in idx if not where[k].inside}
        ramping = sorted(k for k in idx if outside & set(self._group_of[k]))
        q_target = q_meas.copy()
        if ramping:
            joints = sorted({j for k in ramping for j in self._act_joints[k]})
            q_target[joints] = np.clip(q_meas[joints], p.safe_lower_rad[joints], p.safe_upper_rad[joints])
        target_ticks = np.clip(p.actuator_ticks(np.clip(q_target, p.lower_rad, p.upper_rad)), self._tick_lo,
                               self._tick_hi)  # fmt: skip
        goals = {}
        for i in idx:
            if i in ramping:
                goals[self.ids[i]] = int(target_ticks[i])
            else:  # inside: hold exactly where it is (its reading is inside its range)
                goals[self.ids[i]] = int(np.clip(fresh[i], self._tick_lo[i], self._tick_hi[i]))
        if ramping:
            self._start_ramps(ramping, where, q_meas, q_target)
        t_hold = self._send_goals(goals, "hold")
        # the rate limiter restarts from where these servos are (their ramp target while being eased in), at the
        # time that hold went out (not the time of the last tick: QA saw that license a 10x step)
        q_now = np.clip(q_target, p.lower_rad, p.upper_rad)
        self._restart_limiter(sorted({j for i in idx for j in self._act_joints[i]}), q_now, t_hold)
        for i in idx:
            self.port.write(self.ids[i], self.models[i], "torque_enable", 1)
            self.motors[i].goal_ticks = goals[self.ids[i]]

    def _same_value_note(self, idx: list[int], fresh: dict[int, int]) -> str | None:
        vals = {fresh[i] for i in idx if i in fresh}
        if len(idx) < 2 or len(vals) != 1:
            return None
        v = vals.pop()
        return (f"{self._where()}: all {len(idx)} servos read exactly the same position, {v} ticks. Real encoders "
                "never agree to the tick: the servos were probably just reset or re-flashed, are not reporting "
                "their encoders (power), or the hand was assembled at a calibration jig. Check with "
                f"'b2h-robot hw status --port PORT --hand {self.profile.name}' before trusting them")  # fmt: skip

    def _out_of_limits_message(self, far: list[Placement], same: str | None) -> str:
        p, opt = self.profile, self.options
        lines = [f"{self._where()}: refusing to turn torque on: {len(far)} servo(s) read outside their joint "
                 f"limits by more than the profile's tolerance ({p.open_tolerance_rad:.3f} rad = "
                 f"{np.degrees(p.open_tolerance_rad):.1f} deg, [safety] open_tolerance_rad):"]  # fmt: skip
        lines += [f"  {pl.describe()}" for pl in far]
        if same:
            lines.append(same)
        lines.append(
            "A servo this far outside means a wrong calibration ('zero_ticks' of that actuator in "
            f"{p.source_path.name}), a servo from another hand or the wrong profile, or a finger bent by hand. "
            f"Fix: check the readings with 'b2h-robot hw status --port PORT --hand {p.name}'; re-record the zeros "
            f"with 'b2h-robot hw calibrate --port PORT --hand {p.name}' and copy zero_ticks into the profile; or "
            "move the finger back by hand with torque off. To have the servos ease themselves into range instead, "
            f"add out_of_limits=ramp to the sink URI (speed ramp_speed={opt.ramp_speed_rad_s:g} rad/s).")
        return "\n".join(lines)

    def _start_ramps(self, ramping: list[int], where: list[Placement], q_meas: np.ndarray,
                     q_target: np.ndarray) -> None:  # fmt: skip
        """Slow the servos' own speed limit, so the goal inside the limits is approached slowly."""
        p = self.profile
        joints = sorted({j for k in ramping for j in self._act_joints[k]})
        v = float(min(self.options.ramp_speed_rad_s, p.velocity_cap_rad_s[joints].min()))
        reg, unit = self._speed_register()
        raw = max(1, int(np.floor(v * self._servo_speed_factor / unit)))
        dist = float(np.abs(q_target - q_meas)[joints].max())
        eta = dist / v
        now = time.monotonic()
        target = np.clip(p.actuator_ticks(np.clip(q_target, p.lower_rad, p.upper_rad)), self._tick_lo, self._tick_hi)
        for k in ramping:
            self.port.write(self.ids[k], self.models[k], reg, raw)
            self.motors[k].ramp_target_ticks = int(target[k])
            self._ramp_prev.pop(k, None)
            self._ramp_deadline[k] = now + 2.0 * eta + 2.0
            self._t_ramp0[k] = now
            self.counters.ramps += 1
        outside = [where[k] for k in ramping if not where[k].inside]
        log.warning("%s: easing %s into range at %.2f rad/s (%s = %d), about %.1f s:\n%s", self._where(),
                    ", ".join(self._names(k) for k in ramping), v, reg, raw, eta,
                    "\n".join(f"  {pl.describe()}" for pl in outside))  # fmt: skip

    def _check_ramps(self) -> None:
        """After a read: servos being eased in that are now inside their limits are held there."""
        ramping = [i for i, st in enumerate(self.motors) if st.ramp_target_ticks is not None]
        if not ramping:
            return
        ticks = self._known_ticks({i: st.position_ticks for i, st in enumerate(self.motors)
                                   if st.position_ticks is not None})  # fmt: skip
        where = placements(self.profile, ticks, self._tick_lo, self._tick_hi)
        now = time.monotonic()
        for g in {tuple(self._group_of[i]) for i in ramping}:
            # there: inside the limits and at its target (2 ticks) or stopped short of it (a load, friction)
            there = all(where[k].inside and not self.motors[k].silent
                        and (abs(int(ticks[k]) - self.motors[k].ramp_target_ticks) <= 2
                             or self._ramp_prev.get(k) == int(ticks[k])) for k in g)  # fmt: skip
            for k in g:
                self._ramp_prev[k] = int(ticks[k])
            if there:
                self._end_ramp(list(g), ticks)
            elif now > max(self._ramp_deadline.get(k, now) for k in g):
                msg = (f"{self._where()}: {', '.join(self._names(k) for k in g)} did not get into range in "
                       f"{now - min(self._t_ramp0.get(k, now) for k in g):.1f} s (blocked?); torque off for them:\n"
                       + "\n".join(f"  {where[k].describe()}" for k in g))  # fmt: skip
                log.error("%s", msg)
                self.port.sync_write(self.table, "torque_enable", {self.ids[k]: 0 for k in g})
                for k in g:
                    self.motors[k].ramp_target_ticks = None
                    self.motors[k].held_off = "did not get into range"
                    self.counters.held_off += 1

    def _check_held_off(self) -> None:
        """A servo kept torque-off for being outside its limits is engaged once it reads inside again
        (someone moved the finger back by hand)."""
        off = [i for i, st in enumerate(self.motors) if st.held_off and not st.silent and st.position_ticks is not None]
        if not off or self.limp:
            return
        ticks = self._known_ticks({i: st.position_ticks for i, st in enumerate(self.motors)
                                   if st.position_ticks is not None})  # fmt: skip
        where = placements(self.profile, ticks, self._tick_lo, self._tick_hi)
        for g in {tuple(self._group_of[i]) for i in off}:
            if all(where[k].inside for k in g):
                log.warning("%s: %s inside the limits again; engaging", self._where(),
                            ", ".join(self._names(k) for k in g))  # fmt: skip
                self._engage(list(g), refuse=False)

    def _end_ramp(self, g: list[int], ticks: np.ndarray) -> None:
        """Hold the group where it is now (inside), restore its speed register, hand it to the rate limiter."""
        p = self.profile
        goals = {self.ids[k]: int(ticks[k]) for k in g}
        t_hold = self._send_goals(goals, "hold")
        reg, _unit = self._speed_register()
        for k in g:
            self.port.write(self.ids[k], self.models[k], reg, self._speed_default(k))
            self.motors[k].goal_ticks = goals[self.ids[k]]
            self.motors[k].ramp_target_ticks = None
            self.motors[k].outside_rad = 0.0
        q = np.clip(p.joints_from_ticks(ticks), p.lower_rad, p.upper_rad)
        joints = sorted({j for k in g for j in self._act_joints[k]})
        # the next tick's step is measured from this hold and the time it went out (it used to be from the last
        # tick's time: a stale dt, up to max_step_dt_s, licensed a 0.3 rad step 5 ms after the hold)
        self._restart_limiter(joints, q, t_hold)
        log.warning("%s: %s inside the limits now, after %.1f s; following commands again", self._where(),
                    ", ".join(self._names(k) for k in g), time.monotonic() - min(self._t_ramp0[k] for k in g))

    def _wait_ramps(self, poll_s: float = 0.02) -> None:
        """At open: block until every servo being eased in is inside its limits (or its deadline passed).

        ``self.stop_event`` (a ``threading.Event``, set by the node's stop: Ctrl-C, SIGTERM) is checked every
        step: once set, the servos still being eased in stop where they are (torque off, see
        :meth:`_stop_ramps`) and this returns at once, so the operator's stop is never waited out.
        """
        while any(st.ramp_target_ticks is not None for st in self.motors):
            if self.stop_event is not None and self.stop_event.is_set():
                self._stop_ramps()
                return
            time.sleep(poll_s)
            self.poll()
        stuck = [self._names(i) for i, st in enumerate(self.motors) if st.held_off]
        if stuck:
            raise OutOfLimitsError(f"{self._where()}: {', '.join(stuck)} did not get into range; torque is off. "
                                   "Check for a blocked finger or a wrong calibration (docs/bringup.md)")

    def _stop_ramps(self) -> None:
        """Stop every servo being eased in where it is: torque off (a hold there could be a goal outside the
        limits), speed register restored; they stay held off, the others are left to the normal shutdown."""
        ramping = sorted({k for i, st in enumerate(self.motors) if st.ramp_target_ticks is not None
                          for k in self._group_of[i]})  # fmt: skip
        self.port.sync_write(self.table, "torque_enable", {self.ids[k]: 0 for k in ramping})
        reg, _unit = self._speed_register()
        for k in ramping:
            self.motors[k].ramp_target_ticks = None
            self.motors[k].held_off = "stopped while being eased into range"
            self.counters.held_off += 1
            try:
                self.port.write(self.ids[k], self.models[k], reg, self._speed_default(k))
            except BusError as e:  # torque is off already; the register is restored at the next open
                log.warning("%s: servo %d: restoring %s failed: %s", self._where(), self.ids[k], reg, e)
        log.warning("%s: stop requested while easing %s into range: stopped there, torque off", self._where(),
                    ", ".join(self._names(k) for k in ramping))  # fmt: skip
