"""A Modbus client for the Inspire RH56DFTP hand (pymodbus; TCP, or RTU over RS-485).

It speaks the register map of ``registers.py`` (one table, the manual's names) and
turns the hand's readings into the toolkit's terms: actuator closure 0 (open) .. 1
(closed) per finger group, joint positions through the simulated hand's couplings,
and taxel readings in the simulator's :class:`~tactilekit.interfaces.TaxelLayout`
order, so that a reading becomes a :class:`~tactilekit.types.TactileFrame` with the
same ``taxel_ids`` and ``sensor_ids`` as in simulation.

Every failure on the wire is one :class:`~tactilekit.errors.ExecutionError` line that
names the hand's address and the register; bad values are an
:class:`~tactilekit.errors.InputError` before anything is sent.

Tested against :mod:`.emulator` only (``docs/hardware.md`` says what that covers).
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tactilekit.errors import ExecutionError, InputError, TactilekitError
from tactilekit.interfaces import TaxelLayout
from tactilekit.types import TactileFrame

from . import registers as R

#: Defaults of the tactile RH56DFTP as public drivers use them.
DEFAULT_HOST = "192.168.11.210"
DEFAULT_PORT = 6000
DEFAULT_DEVICE_ID = 1
#: Default pressure (0..1 of full scale) above which a taxel counts as in contact. Ours:
#: clears the unloaded sensor's noise floor; tune it on the real hand (docs/hardware.md).
DEFAULT_THRESHOLD = 0.05

_EXCEPTION_NAMES = {
    1: "illegal function",
    2: "illegal data address",
    3: "illegal data value",
    4: "device failure",
    5: "acknowledge",
    6: "device busy",
    8: "memory parity error",
    10: "gateway path unavailable",
    11: "gateway target failed to respond",
}


def _pymodbus() -> Any:
    try:
        import pymodbus.client
        import pymodbus.exceptions
    except ImportError as exc:
        raise InputError(
            "the Inspire hand driver needs pymodbus: pip install 'tactilekit[hardware]'"
        ) from exc
    # pymodbus logs every failed request (with hex dumps) before the driver turns it
    # into one error line; without a handler of the user's, Python would print those
    # logs to stderr. They still reach any handler the user configures.
    logger = logging.getLogger("pymodbus")
    if not any(isinstance(h, logging.NullHandler) for h in logger.handlers):
        logger.addHandler(logging.NullHandler())
    return pymodbus


def _block_at(address: int) -> str:
    """The name of the register block holding ``address`` (for error messages)."""
    for r in R.REGISTERS:
        if r.address <= address < r.end:
            return r.name
    return "an unmapped address"


@dataclass(frozen=True)
class HandState:
    """One reading of the hand's actuators.

    Attributes
    ----------
    angles : (6,) int
        ``ANGLE_ACT``, 1000 open .. 0 closed, in :data:`registers.DOF` order.
    forces : (6,) int
        ``FORCE_ACT``, g (signed).
    status : (6,) int
        ``STATUS`` codes (:data:`registers.STATUS_CODES`).
    errors : (6,) int
        ``ERROR`` bits (:data:`registers.ERROR_BITS`).
    """

    angles: np.ndarray
    forces: np.ndarray
    status: np.ndarray
    errors: np.ndarray

    @property
    def closure(self) -> np.ndarray:
        """(6,) float64 actuator closure, 0 open .. 1 closed."""
        return closure_from_angles(self.angles)

    @property
    def forces_n(self) -> np.ndarray:
        """(6,) float64 forces, N."""
        return np.asarray(self.forces, np.float64) * R.GRAM_FORCE

    def faults(self) -> list[str]:
        """One phrase per DOF with raised error bits, e.g. ``"index: stall"``."""
        out = []
        for dof, bits in zip(R.DOF, self.errors.tolist(), strict=True):
            names = [n for b, n in R.ERROR_BITS.items() if bits & (1 << b)]
            if bits:
                out.append(f"{dof}: {', '.join(names) or f'error bits {bits:#x}'}")
        return out


def closure_from_angles(angles: Sequence[int] | np.ndarray) -> np.ndarray:
    """(6,) float64 closure 0 (open) .. 1 (closed) from ``ANGLE_*`` values (1000 open)."""
    a = np.asarray(angles, np.float64)
    return np.clip(1.0 - a / 1000.0, 0.0, 1.0)


def angles_from_closure(closure: Sequence[float] | np.ndarray) -> list[int]:
    """``ANGLE_SET`` values (1000 open .. 0 closed) from closures 0 .. 1."""
    c = np.asarray(closure, np.float64)
    if c.shape != (6,) or not np.all((c >= 0) & (c <= 1)):
        raise InputError(f"closure must be 6 values in [0, 1], got {c.tolist()}")
    return np.rint(1000.0 * (1.0 - c)).astype(int).tolist()


def taxels_to_frame(
    raw: np.ndarray,
    layout: TaxelLayout,
    link_poses: Mapping[str, np.ndarray],
    threshold: float = DEFAULT_THRESHOLD,
    time: float = 0.0,
    interaction: int = 0,
    full_scale: int = R.TAXEL_FULL_SCALE,
) -> TactileFrame:
    """The taxels above ``threshold`` as a frame in the frame of ``link_poses``.

    Parameters
    ----------
    raw : (n,) int
        Readings in ``layout`` order (``InspireHandDriver.read_taxels``), 0..full_scale.
    layout : TaxelLayout
        The gripper's taxels (positions and skin normals in their links' frames).
    link_poses : mapping of str to (4, 4) float64
        Pose of every link that carries a taxel in contact, from forward kinematics of
        the measured joints (world or hand frame: the frame's points come out in it).
    threshold : float
        Pressure (0..1 of full scale) a taxel must exceed to count as in contact.
    time : float
        Time stamp of the reading, s.
    interaction : int
        Interaction index for the frame.

    Returns
    -------
    TactileFrame
        Points at the taxels, normals against the skin normals (a pad pressed on a
        surface faces it, so the surface's outward normal is minus the skin's),
        pressure = raw / full_scale, ``taxel_ids`` into ``layout``.
    """
    v = np.asarray(raw).reshape(-1)
    if len(v) != len(layout):
        raise InputError(f"{len(v)} taxel readings for a layout of {len(layout)} taxels")
    if not 0.0 <= threshold < 1.0:
        raise InputError(f"contact threshold must be in [0, 1), got {threshold}")
    pressure = np.clip(v.astype(np.float64) / full_scale, 0.0, 1.0)
    hit = np.flatnonzero(pressure > threshold)
    if len(hit) == 0:
        return TactileFrame.empty(time, interaction)
    links = layout.links[hit]
    names, inv = np.unique(links.astype(str), return_inverse=True)
    missing = [n for n in names if n not in link_poses]
    if missing:
        raise InputError(f"no pose given for link(s) {', '.join(missing)} (taxels in contact)")
    T = np.stack([np.asarray(link_poses[n], np.float64).reshape(4, 4) for n in names])[inv]
    R_ = T[:, :3, :3]
    points = np.einsum("nij,nj->ni", R_, layout.positions[hit]) + T[:, :3, 3]
    normals = -np.einsum("nij,nj->ni", R_, layout.normals[hit])
    return TactileFrame(
        points,
        normals,
        pressure[hit],
        layout.sensor_ids[hit],
        hit.astype(np.int32),
        time=time,
        interaction=interaction,
    )


class InspireHandDriver:
    """The RH56DFTP over Modbus: TCP by default, RTU over RS-485 with ``serial_port``.

    Parameters
    ----------
    host : str
        The hand's IP address (TCP).
    port : int
        TCP port (6000 on the tactile hand).
    device_id : int
        Modbus unit id (``HAND_ID``, 1 from the factory).
    timeout : float
        Seconds to wait for a connection and for each reply.
    retries : int
        Extra tries of a request that got no reply before it fails.
    serial_port : str, optional
        RS-485 device (``/dev/ttyUSB0``): use Modbus RTU instead of TCP.
    baudrate : int
        RTU line rate (the hand's default 115200).
    per_array_reads : bool
        Read taxels one array per request (17 requests) instead of the fewest the
        protocol allows (9), for a hand whose reads do not run across arrays.
    gripper : Gripper, optional
        The model whose taxel layout and finger groups the readings are mapped onto;
        the simulated Inspire hand by default.
    """

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        device_id: int = DEFAULT_DEVICE_ID,
        timeout: float = 1.0,
        retries: int = 1,
        serial_port: str | None = None,
        baudrate: int = 115200,
        per_array_reads: bool = False,
        gripper: Any = None,
    ):
        if not timeout > 0:
            raise InputError(f"timeout must be > 0 s, got {timeout}")
        self.host, self.port = host, int(port)
        self.device_id = int(device_id)
        self.timeout = float(timeout)
        self.retries = int(retries)
        self.serial_port = serial_port
        self.baudrate = int(baudrate)
        if gripper is None:
            from .model import InspireHand

            gripper = InspireHand()
        self.gripper = gripper
        self.layout: TaxelLayout = gripper.taxels()
        self._perm = np.asarray(R.hardware_to_layout(list(self.layout.sensor_names)))
        self.taxel_plan = R.taxel_reads(per_array=per_array_reads)
        #: Requests sent since construction (reads and writes).
        self.requests = 0
        self._client: Any = None

    @property
    def where(self) -> str:
        """The hand's address, for messages."""
        if self.serial_port:
            return f"{self.serial_port} (RTU, unit {self.device_id})"
        return f"{self.host}:{self.port} (unit {self.device_id})"

    # ------------------------------------------------------------------ connection

    def connect(self) -> InspireHandDriver:
        """Open the connection; an :class:`ExecutionError` if the hand does not answer."""
        if self._client is not None:
            return self
        pm = _pymodbus()
        if self.serial_port:
            try:
                import serial  # noqa: F401  pymodbus's RTU transport
            except ImportError as exc:
                raise InputError("Modbus RTU needs pyserial: pip install pyserial") from exc
            client = pm.client.ModbusSerialClient(
                self.serial_port,
                baudrate=self.baudrate,
                timeout=self.timeout,
                retries=self.retries,
            )
        else:
            client = pm.client.ModbusTcpClient(
                self.host, port=self.port, timeout=self.timeout, retries=self.retries
            )
        if not client.connect():
            client.close()
            raise ExecutionError(
                f"cannot reach the Inspire hand at {self.where}: no connection within "
                f"{self.timeout:g} s (check the address, the cable and the hand's power)"
            )
        self._client = client
        return self

    def close(self) -> None:
        """Close the connection (the hand keeps its last set points)."""
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self) -> InspireHandDriver:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --------------------------------------------------------------------- wire

    def _call(self, op: str, address: int, count: int, values: list[int] | None = None) -> Any:
        """One request; every failure becomes one ExecutionError line."""
        if self._client is None:
            self.connect()
        pm = _pymodbus()
        what = f"{op} of {count} register(s) at {address} ({_block_at(address)})"
        self.requests += 1
        try:
            if values is None:
                rr = self._client.read_holding_registers(
                    address, count=count, device_id=self.device_id
                )
            elif len(values) == 1:
                rr = self._client.write_register(address, values[0], device_id=self.device_id)
            else:
                rr = self._client.write_registers(address, values, device_id=self.device_id)
        except pm.exceptions.ConnectionException as exc:
            self.close()
            raise ExecutionError(f"lost the Inspire hand at {self.where} during {what}") from exc
        except pm.exceptions.ModbusIOException as exc:
            # A reply may still arrive for the timed-out request and be taken for the
            # next one's: start the next request on a fresh connection.
            self.close()
            raise ExecutionError(
                f"Inspire hand at {self.where}: no reply to the {what} within {self.timeout:g} s"
            ) from exc
        except pm.exceptions.ModbusException as exc:
            self.close()
            raise ExecutionError(f"Inspire hand at {self.where}: {what} failed: {exc}") from exc
        if rr.isError():
            code = getattr(rr, "exception_code", None)
            meaning = _EXCEPTION_NAMES.get(code, "unknown")
            raise ExecutionError(
                f"Inspire hand at {self.where} refused the {what}: "
                f"Modbus exception {code} ({meaning})"
            )
        return rr

    def read(self, name: str) -> np.ndarray:
        """(count,) int64 raw values of block ``name`` (signed where the table says)."""
        reg = R.register(name)
        if "r" not in reg.access:
            raise InputError(f"{reg.name} is write-only")
        regs = np.asarray(self._call("read", reg.address, reg.count).registers, np.int64)
        if reg.width == 1:
            regs = regs & 0xFF
        elif reg.signed:
            regs = np.where(regs >= 0x8000, regs - 0x10000, regs)
        return regs

    def write(self, name: str, values: Sequence[int] | np.ndarray) -> None:
        """Write block ``name``; -1 in a ``*_SET`` block leaves that DOF as it is."""
        reg = R.register(name)
        if "w" not in reg.access:
            raise InputError(f"{reg.name} is read-only")
        v = [int(x) for x in np.asarray(values).reshape(-1)]
        if len(v) != reg.count:
            raise InputError(f"{reg.name} takes {reg.count} value(s), got {len(v)}")
        leave = reg.name.endswith("_SET")
        for dof, x in enumerate(v):
            if not (reg.lo <= x <= reg.hi or (leave and x == -1)):
                label = R.DOF[dof] if reg.count == 6 else reg.name
                raise InputError(f"{reg.name}[{label}] must be in {reg.lo}..{reg.hi}, got {x}")
        self._call("write", reg.address, reg.count, [x & 0xFFFF for x in v])

    # ----------------------------------------------------------------- commands

    def clear_errors(self) -> None:
        """Clear the actuators' error bits (``CLEAR_ERROR`` = 1)."""
        self.write("CLEAR_ERROR", [1])

    def calibrate_forces(self) -> None:
        """Zero the force sensors (``GESTURE_FORCE_CLB`` = 1); hand open and untouched."""
        self.write("GESTURE_FORCE_CLB", [1])

    def set_angles(self, angles: Sequence[int]) -> None:
        """Six ``ANGLE_SET`` values, 1000 open .. 0 closed (-1: leave that DOF)."""
        self.write("ANGLE_SET", angles)

    def set_forces(self, grams: Sequence[int]) -> None:
        """Six ``FORCE_SET`` limits, g (0 .. 3000)."""
        self.write("FORCE_SET", grams)

    def set_speeds(self, speeds: Sequence[int]) -> None:
        """Six ``SPEED_SET`` values, 0 .. 1000 of the maximum speed."""
        self.write("SPEED_SET", speeds)

    def set_closure(self, closure: Mapping[str, float] | Sequence[float]) -> None:
        """Command closure 0 (open) .. 1 (closed), by finger group name or in DOF order;
        groups not named are left where they are."""
        if isinstance(closure, Mapping):
            unknown = sorted(set(closure) - set(R.DOF))
            if unknown:
                raise InputError(f"unknown finger group(s) {', '.join(unknown)}; DOF: {R.DOF}")
            angles = [
                angles_from_closure([closure[d]] * 6)[0] if d in closure else -1 for d in R.DOF
            ]
        else:
            angles = angles_from_closure(closure)
        self.set_angles(angles)

    def open(self) -> None:
        """Open every DOF (all angles 1000)."""
        self.set_angles([1000] * 6)

    # ----------------------------------------------------------------- readings

    def angles(self) -> np.ndarray:
        """(6,) int64 ``ANGLE_ACT``, 1000 open .. 0 closed."""
        return self.read("ANGLE_ACT")

    def forces(self) -> np.ndarray:
        """(6,) int64 ``FORCE_ACT``, g."""
        return self.read("FORCE_ACT")

    def status(self) -> np.ndarray:
        """(6,) int64 ``STATUS`` codes."""
        return self.read("STATUS")

    def errors(self) -> np.ndarray:
        """(6,) int64 ``ERROR`` bits."""
        return self.read("ERROR")

    def state(self) -> HandState:
        """Angles, forces, status and errors (four requests)."""
        return HandState(self.angles(), self.forces(), self.status(), self.errors())

    def joint_positions(self, angles: Sequence[int] | np.ndarray | None = None) -> dict[str, float]:
        """Joint positions (rad) of the model's joints from ``ANGLE_ACT`` values (read
        now when omitted), through the model's finger-group couplings."""
        a = self.angles() if angles is None else np.asarray(angles)
        c = closure_from_angles(a)
        return self.gripper.joint_positions(dict(zip(R.DOF, c.tolist(), strict=True)))

    def read_taxels(self) -> np.ndarray:
        """(1062,) uint16 taxel readings (0..4095) in the model's layout order."""
        parts = [self._call("read", a, n).registers for a, n in self.taxel_plan]
        hw = np.concatenate([np.asarray(p, np.uint16) for p in parts])
        if len(hw) != R.TAXEL_COUNT:
            raise ExecutionError(
                f"Inspire hand at {self.where} sent {len(hw)} taxels, expected {R.TAXEL_COUNT}"
            )
        return hw[self._perm]

    def taxel_frame(
        self,
        link_poses: Mapping[str, np.ndarray],
        threshold: float = DEFAULT_THRESHOLD,
        time_s: float | None = None,
        interaction: int = 0,
        raw: np.ndarray | None = None,
    ) -> TactileFrame:
        """Read the taxels (or use ``raw``) and return the contacts as a frame.

        ``link_poses`` maps link names to (4, 4) poses from forward kinematics of the
        measured joints (see :func:`taxels_to_frame`); ``time_s`` defaults to the
        monotonic clock.
        """
        if raw is None:
            raw = self.read_taxels()
        t = time.monotonic() if time_s is None else float(time_s)
        return taxels_to_frame(raw, self.layout, link_poses, threshold, t, interaction)


def main(argv: Sequence[str] | None = None) -> int:
    """First-run check: print the hand's state and each array's strongest taxel."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m tactilekit_plugins.grippers.inspire.driver")
    ap.add_argument("host", nargs="?", default=DEFAULT_HOST)
    ap.add_argument("--port", type=int, default=DEFAULT_PORT)
    ap.add_argument("--device-id", type=int, default=DEFAULT_DEVICE_ID)
    ap.add_argument("--serial", default=None, help="RS-485 device: use Modbus RTU")
    ap.add_argument("--watch", type=float, default=0.0, help="repeat for this many seconds")
    ap.add_argument("--timeout", type=float, default=1.0, help="per request, s")
    args = ap.parse_args(argv)
    try:
        hand = InspireHandDriver(
            args.host,
            args.port,
            device_id=args.device_id,
            serial_port=args.serial,
            timeout=args.timeout,
        )
        return _report(hand, args.watch)
    except TactilekitError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code


def _report(hand: InspireHandDriver, watch: float) -> int:
    names = hand.layout.sensor_names
    end = time.monotonic() + watch
    with hand:
        while True:
            s = hand.state()
            raw = hand.read_taxels()
            print("angles", s.angles.tolist(), "forces g", s.forces.tolist())
            print("status", [R.STATUS_CODES.get(int(c), c) for c in s.status], s.faults())
            for sid, name in enumerate(names):
                idx = np.flatnonzero(hand.layout.sensor_ids == sid)
                k = idx[np.argmax(raw[idx])]
                print(f"  {name:14s} max {int(raw[k]):4d} at taxel {int(k - idx[0])}")
            if time.monotonic() >= end:
                return 0
            time.sleep(0.2)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
