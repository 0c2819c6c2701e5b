"""The Inspire RH56DFTP register map: one table, with the manual's names.

Sources: the facts in ``../shared/facts/inspire-rh56dftp-and-ur5e.md`` (register map as
public drivers use it, verified against nothing but those drivers) and the public
RH56DFTP driver code that names the fields after the user manual V1.0.0. Check a row
against the manual before trusting a write to it (``docs/hardware.md``, first run).

Addressing
----------
The manual's addresses count **bytes**. A field is 1 byte (ids, error, status and
temperature codes) or 2 bytes (angles, forces, speeds, taxels: big-endian 16-bit), and
one Modbus register carries one field: a read of ``count`` registers starting at a
field's address returns that field and the ``count - 1`` fields after it. So the
six 2-byte ``ANGLE_SET`` values sit at 1486, 1488, ... 1496, and a read of six
registers at 1486 returns all six. The public drivers do exactly this (write one DOF
at ``ANGLE_SET + 2 * i``, read six registers at ``ANGLE_ACT``, read a 3 x 3 tip array
as 9 registers at its 18-byte range).

The 1062 taxels are 2-byte fields at 3000 .. 5123 with no gaps, in the simulator's
layout order (``plugins/grippers/inspire/model.py``): pinky, ring, middle, index (each
tip 3 x 3, nail 12 x 8, pad 10 x 8), thumb (tip, nail, middle 3 x 3, pad 12 x 8), palm.
A Modbus read carries at most 125 registers, so the whole frame takes
ceil(1062 / 125) = 9 reads (:func:`taxel_reads`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

#: Modbus's limit on registers per read (function 0x03: 125 x 2 bytes fit in a PDU).
MAX_READ = 125
#: Modbus's limit on registers per write (function 0x10).
MAX_WRITE = 123

#: DOF order of every 6-value block; the names are the simulator's finger groups.
DOF = ("pinky", "ring", "middle", "index", "thumb_bend", "thumb_rotation")

#: 1 gram-force in newtons: FORCE_SET / FORCE_ACT are in grams (public DFTP drivers:
#: "0..3000, 3000 g"). The facts' older RH56 notes call the force command unitless
#: 0..1000; see docs/hardware.md before relying on newtons.
GRAM_FORCE = 9.80665e-3

#: Taxel full scale: 12-bit readings.
TAXEL_FULL_SCALE = 4095

#: Status codes of STATUS(m) (facts; public drivers add 255 = error).
STATUS_CODES = {
    0: "releasing",
    1: "grasping",
    2: "position reached",
    3: "force reached",
    5: "current protection",
    6: "stall",
    7: "fault",
    255: "error",
}
#: Bits of ERROR(m) (public DFTP drivers).
ERROR_BITS = {
    0: "stall",
    1: "over-temperature",
    2: "over-current",
    3: "motor abnormal",
    4: "communication fault",
}


@dataclass(frozen=True)
class Register:
    """One block of fields in the hand's address space.

    Attributes
    ----------
    name : str
        The manual's name (``ANGLE_SET``; the DOF or taxel index is implied).
    alias : str
        The name public drivers and the facts use (``angleSet``).
    address : int
        Byte address of the first field.
    count : int
        Number of fields (6 per-DOF values, rows * cols taxels, 1 for a command).
    width : int
        Bytes per field, 1 or 2; consecutive fields are ``width`` addresses apart.
    access : str
        ``"r"``, ``"w"`` or ``"rw"``.
    lo, hi : int
        Valid raw range of a field.
    unit : str
        What one raw unit is.
    scale : float
        SI value of one raw unit (0 where there is no SI unit).
    signed : bool
        Whether the 16-bit value is two's complement.
    what : str
        One line from the manual / the facts.
    sensor : str
        For taxel blocks, the simulator's array name (``pinky_tip``); else "".
    shape : tuple of int
        For taxel blocks, (rows, cols) as the hand sends them, row-major.
    transpose : bool
        For taxel blocks, whether the hand's rows are the layout's columns.
    """

    name: str
    alias: str
    address: int
    count: int
    width: int
    access: str
    lo: int
    hi: int
    unit: str
    scale: float
    signed: bool
    what: str
    sensor: str = ""
    shape: tuple[int, int] = (0, 0)
    transpose: bool = False

    @property
    def end(self) -> int:
        """First byte address after the block."""
        return self.address + self.count * self.width

    def field(self, i: int) -> int:
        """Byte address of field ``i``."""
        if not 0 <= i < self.count:
            raise IndexError(f"{self.name} has {self.count} fields, not {i}")
        return self.address + i * self.width


#: SI value of one raw unit, by unit (absent: no SI unit).
UNIT_SCALE = {"g": GRAM_FORCE, "mA": 1e-3, "degC": 1.0, "taxel": 1.0 / TAXEL_FULL_SCALE}

# The map without the taxels. Columns: the manual's name, the public drivers' alias,
# byte address, fields, bytes per field, access, raw range, unit, what. Fields the
# toolkit does not use are left out, not guessed.
# fmt: off
_MAP = (
    ("HAND_ID",           "ID",         1000, 1, 1, "rw", 1,      254,   "",       "unit id"),
    ("REDU_RATIO",        "baudrate",   1002, 1, 1, "rw", 0,      4,     "code",   "RS-485 rate"),
    ("CLEAR_ERROR",       "clearErr",   1004, 1, 1, "w",  0,      1,     "",       "1: clear"),
    ("SAVE",              "save",       1005, 1, 1, "w",  0,      1,     "",       "1: to flash"),
    ("RESET_PARA",        "resetPara",  1006, 1, 1, "w",  0,      1,     "",       "1: defaults"),
    ("GESTURE_FORCE_CLB", "forceClb",   1009, 1, 1, "w",  0,      1,     "",       "zero forces"),
    ("POS_SET",           "posSet",     1474, 6, 2, "rw", 0,      2000,  "step",   "0 open..2000"),
    ("ANGLE_SET",         "angleSet",   1486, 6, 2, "rw", 0,      1000,  "1/1000", "1000 open..0"),
    ("FORCE_SET",         "forceSet",   1498, 6, 2, "rw", 0,      3000,  "g",      "force limits"),
    ("SPEED_SET",         "speedSet",   1522, 6, 2, "rw", 0,      1000,  "1/1000", "of max speed"),
    ("POS_ACT",           "posAct",     1534, 6, 2, "r",  0,      2000,  "step",   "actual steps"),
    ("ANGLE_ACT",         "angleAct",   1546, 6, 2, "r",  0,      1000,  "1/1000", "actual angles"),
    ("FORCE_ACT",         "forceAct",   1582, 6, 2, "r",  -32768, 32767, "g",      "actual forces"),
    ("CURRENT",           "current",    1594, 6, 2, "r",  0,      65535, "mA",     "currents"),
    ("ERROR",             "errCode",    1606, 6, 1, "r",  0,      255,   "bits",   "ERROR_BITS"),
    ("STATUS",            "statusCode", 1612, 6, 1, "r",  0,      255,   "code",   "STATUS_CODES"),
    ("TEMP",              "temp",       1618, 6, 1, "r",  0,      255,   "degC",   "temperatures"),
    ("ACTION_SEQ",        "actionSeq",  2320, 1, 1, "rw", 0,      255,   "",       "gesture"),
    ("ACTION_RUN",        "actionRun",  2322, 1, 1, "w",  0,      1,     "",       "1: run it"),
)
# The taxels: the manual's array name, the simulator's array, byte address, rows x cols
# as the hand sends them (row-major), and whether the hand's rows are the layout's
# columns. 2-byte fields, read-only, 0..4095.
_TOUCH = (
    ("FINGERONE_TIP_TOUCH",     "pinky_tip",    3000, 3,  3, False),
    ("FINGERONE_TOP_TOUCH",     "pinky_nail",   3018, 12, 8, False),
    ("FINGERONE_PALM_TOUCH",    "pinky_pad",    3210, 10, 8, False),
    ("FINGERTWO_TIP_TOUCH",     "ring_tip",     3370, 3,  3, False),
    ("FINGERTWO_TOP_TOUCH",     "ring_nail",    3388, 12, 8, False),
    ("FINGERTWO_PALM_TOUCH",    "ring_pad",     3580, 10, 8, False),
    ("FINGERTHREE_TIP_TOUCH",   "middle_tip",   3740, 3,  3, False),
    ("FINGERTHREE_TOP_TOUCH",   "middle_nail",  3758, 12, 8, False),
    ("FINGERTHREE_PALM_TOUCH",  "middle_pad",   3950, 10, 8, False),
    ("FINGERFOUR_TIP_TOUCH",    "index_tip",    4110, 3,  3, False),
    ("FINGERFOUR_TOP_TOUCH",    "index_nail",   4128, 12, 8, False),
    ("FINGERFOUR_PALM_TOUCH",   "index_pad",    4320, 10, 8, False),
    ("FINGERFIVE_TIP_TOUCH",    "thumb_tip",    4480, 3,  3, False),
    ("FINGERFIVE_TOP_TOUCH",    "thumb_nail",   4498, 12, 8, False),
    ("FINGERFIVE_MIDDLE_TOUCH", "thumb_middle", 4690, 3,  3, False),
    ("FINGERFIVE_PALM_TOUCH",   "thumb_pad",    4708, 12, 8, False),
    # Public drivers reshape the palm's 112 values as 14 x 8; the simulator's palm is 8
    # rows (along the hand axis) x 14 columns. Unverified: see docs/hardware.md.
    ("PALM_TOUCH",              "palm",         4900, 14, 8, True),
)
# fmt: on

#: The register map, in address order.
REGISTERS: tuple[Register, ...] = tuple(
    [
        Register(n, al, a, c, w, acc, lo, hi, u, UNIT_SCALE.get(u, 0.0), lo < 0, what)
        for n, al, a, c, w, acc, lo, hi, u, what in _MAP
    ]
    + [
        Register(
            n,
            n.lower(),
            a,
            r * c,
            2,
            "r",
            0,
            TAXEL_FULL_SCALE,
            "taxel",
            UNIT_SCALE["taxel"],
            False,
            f"{s} tactile array",
            s,
            (r, c),
            t,
        )
        for n, s, a, r, c, t in _TOUCH
    ]
)
BY_NAME: dict[str, Register] = {r.name: r for r in REGISTERS}
#: The taxel blocks in address order.
TOUCH: tuple[Register, ...] = tuple(r for r in REGISTERS if r.sensor)
TAXEL_START = TOUCH[0].address
TAXEL_COUNT = sum(r.count for r in TOUCH)


def register(name: str) -> Register:
    """The block called ``name`` (the manual's name or the public drivers' alias)."""
    if name in BY_NAME:
        return BY_NAME[name]
    for r in REGISTERS:
        if r.alias == name:
            return r
    raise KeyError(f"no register {name!r} in the RH56DFTP map")


def taxel_reads(max_count: int = MAX_READ, per_array: bool = False) -> list[tuple[int, int]]:
    """The (address, count) reads that fetch every taxel, in address order.

    Parameters
    ----------
    max_count : int
        Registers per read (at most :data:`MAX_READ`).
    per_array : bool
        One read per tactile array (17 reads) instead of the fewest reads the protocol
        allows over the contiguous range (9): for a hand whose reads do not cross
        arrays.
    """
    if not 1 <= max_count <= MAX_READ:
        raise ValueError(f"a Modbus read carries 1..{MAX_READ} registers, not {max_count}")
    if per_array:
        blocks = [(r.address, r.count) for r in TOUCH]
    else:
        blocks = [(TAXEL_START, TAXEL_COUNT)]
    reads = []
    for address, count in blocks:
        for k in range(math.ceil(count / max_count)):
            n = min(max_count, count - k * max_count)
            reads.append((address + 2 * k * max_count, n))
    return reads


def hardware_to_layout(sensor_order: list[str]) -> list[int]:
    """Index map: ``layout[i] = hardware[perm[i]]`` for the taxels in address order.

    ``sensor_order`` is the layout's array names in layout order (each array's taxels
    row-major, the layout's rows and columns); a transposed block is read column by
    column.
    """
    start: dict[str, int] = {}
    offset = 0
    for r in TOUCH:
        start[r.sensor] = offset
        offset += r.count
    unknown = [s for s in sensor_order if s not in start]
    if unknown:
        raise ValueError(f"tactile arrays the RH56DFTP does not have: {', '.join(unknown)}")
    by_sensor = {r.sensor: r for r in TOUCH}
    perm: list[int] = []
    for s in sensor_order:
        r = by_sensor[s]
        rows, cols = r.shape
        if r.transpose:
            # layout (i, j) with i < cols, j < rows is hardware (j, i)
            perm += [start[s] + j * cols + i for i in range(cols) for j in range(rows)]
        else:
            perm += range(start[s], start[s] + r.count)
    return perm


def _check_table() -> None:
    """The table's own promises; run at import so a bad edit fails at once."""
    touch_end = TAXEL_START
    for r in TOUCH:
        if r.address != touch_end:
            raise AssertionError(f"{r.name} starts at {r.address}, expected {touch_end}")
        touch_end = r.end
    if TAXEL_COUNT != 1062:
        raise AssertionError(f"the RH56DFTP has 1062 taxels, the table {TAXEL_COUNT}")
    spans = sorted((r.address, r.end, r.name) for r in REGISTERS)
    for (_, e0, n0), (a1, _, n1) in itertools.pairwise(spans):
        if a1 < e0:
            raise AssertionError(f"{n0} overlaps {n1}")


_check_table()
