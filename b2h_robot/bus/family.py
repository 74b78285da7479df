"""One object per servo protocol that owns everything the protocols do differently.

A hand profile's ``bus.protocol`` names one :class:`ServoFamily` in :data:`FAMILIES`:

* ``dynamixel``: ROBOTIS X series over Protocol 2.0 (dynamixel-sdk);
* ``feetech-sts``: Feetech STS/SMS series (STS3215), little-endian words, Sync Read;
* ``feetech-scs``: Feetech SCS series (SCS0009), big-endian words, no Sync Read, no current register.

The family holds the facts as data (its control table, word order, the error bits and where they are
reported, the current and voltage units, the state registers read every few ticks, the baud codes, the
EEPROM lock register) and the few operations built on them (decoding a state block, naming error bits,
the lock sequence around EEPROM writes).  :class:`~b2h_robot.bus.hand_bus.HandBus`, ``b2h-robot hw``,
the emulator in :mod:`b2h_robot.testing` and the hand-profile loader ask it instead of comparing
protocol names.  The numbers come from the vendors' manuals (see :mod:`b2h_robot.bus.tables`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

from b2h_robot.bus.tables import (
    DXL_BAUD_TABLE,
    DXL_ERR_ALERT,
    DXL_FAST_SYNC_READ_MIN_FIRMWARE,
    DXL_HW_BITS,
    DYNAMIXEL_X,
    FEE_BAUD_TABLE,
    FEE_ERR_BITS,
    FEETECH_SCS,
    FEETECH_STS,
    MODELS,
    ControlTable,
    ServoModel,
)

__all__ = ["ServoFamily", "FAMILIES", "MAX_SERVO_ID", "SERVO_PROTOCOLS", "family", "RegisterWriter"]

#: the highest ID a servo may take on any of the families' buses: 253-255 are the protocols' reserved and broadcast
#: IDs (hand profiles and ``b2h-robot hw`` refuse higher ones)
MAX_SERVO_ID = 252


class RegisterWriter(Protocol):
    """What the lock sequence needs of a bus: a register write by name (:class:`~b2h_robot.bus.port.ServoPort`)."""

    def write(self, servo_id: int, model: ServoModel, name: str, value: int) -> None: ...


@dataclass(frozen=True)
class ServoFamily:
    """The servos of one protocol: what a driver, a tool and an emulator must know about them."""

    protocol: str  # the name in hw/*.toml ``bus.protocol``
    vendor: str  # "dynamixel" | "feetech": the packet format and the SDK
    series: str | None  # Feetech series ("sts", "scs"), None for Dynamixel
    table: ControlTable
    big_endian: bool  # word order of 2-byte register values (no 4-byte Feetech values occur)
    protocol_version: float | None  # the one packet protocol version a profile may name (Dynamixel 2.0)
    firmware_register: str  # where the firmware version is read
    #: names of the bits of the error report (Dynamixel: the hardware error status register; Feetech: the
    #: status packet's error byte)
    error_bits: Mapping[int, str]
    #: register holding the error bits when the status byte only flags them (Dynamixel's alert), else None
    hardware_error_register: str | None
    state_registers: tuple[str, ...]  # read every few ticks, as one block
    voltage_register: str
    voltage_units_per_v: float  # raw voltage units per volt
    current_register: str | None  # present current, None where the series has none (SCS)
    current_ma_per_unit: float | None
    load_register: str | None  # present load in 0.1 % of the maximum torque (Feetech), else None
    goal_current_register: str | None  # where a profile's current_limit_ma goes (Dynamixel), else None
    lock_register: str | None  # EEPROM lock (Feetech): 0 opens, 1 closes; None = no lock
    baud_codes: Mapping[int, int]  # baud rate register value -> baud
    scan_bauds: tuple[int, ...]  # the bauds ``b2h-robot hw scan`` tries, in this order
    factory_baud: int  # the baud a new servo of this family answers at (the ``hw`` default without a profile)
    has_broadcast_ping: bool
    has_sync_read: bool  # Sync Read instruction (else one Read per servo)
    fast_sync_read_min_firmware: int | None  # first firmware with Fast Sync Read, None = never
    example_model: str  # the model ``b2h-robot hw emulate`` uses without a hand profile

    # ------------------------------------------------------------------ models
    @property
    def models(self) -> dict[str, ServoModel]:
        return {name: m for name, m in MODELS.items() if m.protocol == self.protocol}

    def model(self, name: str) -> ServoModel:
        """The model called ``name`` (manual spelling accepted); a KeyError names this family's models."""
        key = name.strip().upper().replace("_", "-")
        m = self.models.get(key)
        if m is None:
            raise KeyError(f"{self.protocol}: unknown servo model {name!r}; known: {sorted(self.models)}")
        return m

    def model_by_number(self, number: int) -> ServoModel | None:
        return next((m for m in self.models.values() if m.number == number), None)

    def check_actuator(self, model: str, ticks_per_turn: int, model_number: int | None) -> tuple[str, str] | None:
        """``(field, what is wrong)`` for an actuator entry of a hand profile on this bus, or None when it agrees."""
        try:
            m = self.model(model)
        except KeyError:
            return "model", f"not a {self.protocol} servo; expected one of {sorted(self.models)}"
        if ticks_per_turn != m.ticks_per_turn:
            return "ticks_per_turn", f"the {m.name} has {m.ticks_per_turn} ticks per turn"
        if model_number is not None and model_number != m.number:
            return "model_number", f"the {m.name}'s model number is {m.number}"
        return None

    # ------------------------------------------------------------------ errors
    def status_alert(self, status_error: int) -> bool:
        """Whether a status packet's error byte reports a hardware error."""
        if self.hardware_error_register is not None:
            return bool(status_error & DXL_ERR_ALERT)
        return bool(status_error & 0x7F)

    def status_error_bits(self, status_error: int) -> int:
        """The error bits carried by the status byte itself (0 where they live in a register)."""
        return 0 if self.hardware_error_register is not None else status_error & 0x7F

    def error_names(self, bits: int) -> tuple[str, ...]:
        """Names of the known bits set in ``bits``."""
        return tuple(n for b, n in self.error_bits.items() if bits & b)

    # ------------------------------------------------------------------ units and the state block
    def voltage_v(self, raw: int) -> float:
        return raw / self.voltage_units_per_v

    def current_ma(self, raw: int) -> float:
        if self.current_ma_per_unit is None:
            raise ValueError(f"{self.protocol}: the servos report no current")
        return raw * self.current_ma_per_unit

    def goal_current_raw(self, current_ma: float) -> int:
        if self.current_ma_per_unit is None:
            raise ValueError(f"{self.protocol}: the servos take no goal current")
        return int(round(current_ma / self.current_ma_per_unit))

    def decode_state(self, values: Mapping[str, int]) -> dict[str, Any]:
        """Decoded state registers (by name, signed) -> the :class:`~b2h_robot.bus.hand_bus.MotorStatus` fields."""
        out: dict[str, Any] = {"position_ticks": values["present_position"],
                               "temperature_c": values["present_temperature"]}  # fmt: skip
        if self.current_register is not None and self.current_register in values:
            out["current_ma"] = float(self.current_ma(values[self.current_register]))
        if self.load_register is not None:
            out["load_permille"] = values[self.load_register]
        out["voltage_v"] = self.voltage_v(values[self.voltage_register])
        return out

    def has_fast_sync_read(self, firmware: int) -> bool:
        return self.fast_sync_read_min_firmware is not None and firmware >= self.fast_sync_read_min_firmware

    # ------------------------------------------------------------------ EEPROM
    def unlock_eeprom(self, port: RegisterWriter, servo_id: int, model: ServoModel) -> None:
        """Open the EEPROM for writes (torque must already be off); nothing to do without a lock register."""
        if self.lock_register is not None:
            port.write(servo_id, model, self.lock_register, 0)

    def lock_eeprom(self, port: RegisterWriter, servo_id: int, model: ServoModel) -> None:
        """Close the EEPROM again (after writes; at the servo's new ID after an ID change)."""
        if self.lock_register is not None:
            port.write(servo_id, model, self.lock_register, 1)


_FEETECH_BAUDS = (1_000_000, 500_000, 115_200)

FAMILIES: dict[str, ServoFamily] = {
    f.protocol: f
    for f in (
        ServoFamily(
            protocol="dynamixel", vendor="dynamixel", series=None, table=DYNAMIXEL_X, big_endian=False,
            protocol_version=2.0, firmware_register="firmware_version",
            error_bits=DXL_HW_BITS, hardware_error_register="hardware_error_status",
            state_registers=("present_current", "present_velocity", "present_position", "present_input_voltage",
                             "present_temperature"),
            voltage_register="present_input_voltage", voltage_units_per_v=10.0,
            current_register="present_current", current_ma_per_unit=1.0,  # X series (XC330): 1 mA per unit
            load_register=None, goal_current_register="goal_current", lock_register=None,
            baud_codes=DXL_BAUD_TABLE, scan_bauds=(57600, 1_000_000, 2_000_000, 3_000_000, 4_000_000),
            factory_baud=57600,  # X series e-Manual, "Baud Rate (8)": default 1 = 57 600
            has_broadcast_ping=True, has_sync_read=True, fast_sync_read_min_firmware=DXL_FAST_SYNC_READ_MIN_FIRMWARE,
            example_model="XC330-M288-T",
        ),
        ServoFamily(
            protocol="feetech-sts", vendor="feetech", series="sts", table=FEETECH_STS, big_endian=False,
            protocol_version=None, firmware_register="firmware_major_version",
            error_bits=FEE_ERR_BITS, hardware_error_register=None,
            state_registers=("present_position", "present_velocity", "present_load", "present_voltage",
                             "present_temperature", "status", "present_current"),
            voltage_register="present_voltage", voltage_units_per_v=10.0,
            current_register="present_current", current_ma_per_unit=6.5,  # STS: 6.5 mA per unit
            load_register="present_load", goal_current_register=None, lock_register="lock",
            baud_codes=FEE_BAUD_TABLE, scan_bauds=_FEETECH_BAUDS, factory_baud=1_000_000, has_broadcast_ping=False,
            has_sync_read=True,
            fast_sync_read_min_firmware=None, example_model="STS3215",
        ),
        ServoFamily(
            protocol="feetech-scs", vendor="feetech", series="scs", table=FEETECH_SCS, big_endian=True,
            protocol_version=None, firmware_register="firmware_major_version",
            error_bits=FEE_ERR_BITS, hardware_error_register=None,
            state_registers=("present_position", "present_velocity", "present_load", "present_voltage",
                             "present_temperature"),
            voltage_register="present_voltage", voltage_units_per_v=10.0,
            current_register=None, current_ma_per_unit=None,
            load_register="present_load", goal_current_register=None, lock_register="lock",
            baud_codes=FEE_BAUD_TABLE, scan_bauds=_FEETECH_BAUDS, factory_baud=1_000_000, has_broadcast_ping=False,
            has_sync_read=False,
            fast_sync_read_min_firmware=None, example_model="SCS0009",
        ),
    )
}  # fmt: skip

#: The servo bus protocols, in the order the docs list them (a hand profile may also say "none").
SERVO_PROTOCOLS: tuple[str, ...] = tuple(FAMILIES)


def family(protocol: str) -> ServoFamily:
    """The family of ``protocol``; a ValueError names the known protocols."""
    try:
        return FAMILIES[protocol]
    except KeyError:
        raise ValueError(f"protocol: expected one of {SERVO_PROTOCOLS}, got {protocol!r}") from None
