"""The 2F gripper's behaviour behind its registers (spec §2.3–2.8), on a simulated clock.

The fingers' free position is integrated at the model's real speed; the world is told the
opening they drive towards and answers the opening they actually reach, so a part between
the fingers stops them, which is how object detection arises. Everything here is driven by
``advance(now)`` (called before each request is answered), so no task runs in the background.
"""

from __future__ import annotations

from dataclasses import dataclass

from sdi_hw.config.robotiq import GripperModelSpec
from sdi_hw.fakes.robotiq.errors import ModbusException
from sdi_hw.fakes.robotiq.rtu_slave import ILLEGAL_ADDRESS, RegisterHandler
from sdi_hw.fakes.world.base import CellWorld

CMD_BASE, STATUS_BASE, BLOCK = 1000, 2000, 8
#: Fault classes (spec §2.4).
MAJOR = frozenset(range(0x0A, 0x10))
#: A finger stopped this far (mm) short of where it was driving counts as blocked.
CONTACT_TOLERANCE_MM = 0.5
#: Silence after which gFLT 0x09 (no communication) is reported (spec §2.4: at least 1 s).
NO_COMM_AFTER_S = 1.0
#: Automatic release moves at the slowest speed (rSP = 0).
AUTO_RELEASE_SPEED_BYTE = 0


@dataclass
class Command:
    act: bool = False
    gto: bool = False
    atr: bool = False
    ard: bool = False
    position: int = 0
    speed: int = 0
    force: int = 0

    @classmethod
    def from_registers(cls, regs: list[int]) -> Command:
        a = regs[0] >> 8
        return cls(
            act=bool(a & 1),
            gto=bool(a & 8),
            atr=bool(a & 16),
            ard=bool(a & 32),
            position=regs[1] & 0xFF,
            speed=regs[2] >> 8,
            force=regs[2] & 0xFF,
        )


class GripperModel(RegisterHandler):
    """Registers 1000–1007 in, 2000–2007 out, and the finger motion behind them."""

    def __init__(
        self,
        world: CellWorld,
        spec: GripperModelSpec,
        *,
        activation_s: float,
        now: float,
        line: tuple[float, float] | None = None,
    ) -> None:
        self.world = world
        self.spec = spec
        #: The position → opening line (opening at count 0 in mm, mm per count): None is the
        #: model's nominal one, straight between its end stops; a perturbed cell's differs.
        self.line = line
        self.activation_s = activation_s
        self.out_regs = [0] * BLOCK
        self.cmd = Command()
        # status
        self.gACT = self.gGTO = self.gSTA = self.gOBJ = self.gFLT = self.kFLT = 0
        self.gPR = 0
        self.pos = float(spec.open_count)  # power-up: wherever the fingers were; say open
        self.gCU = 0
        # motion
        self._t = now
        self._last_request = now
        self._act_start: float | None = None
        self._moving = False
        self._target = self.pos
        self._speed_byte = 0
        self._holding = False
        self._pending_move = False
        self._releasing = False
        self._no_comm_shown = False
        # fault hooks
        self.activation_blocked = False
        self.activation_hangs = False
        self.inner_stop_mm: float | None = None  # an internal-grip object: opening stops here
        self.minor_until: float | None = None

    # --- units -----------------------------------------------------------------------
    def opening_mm(self, count: float) -> float:
        s = self.spec
        if self.line is not None:
            open_mm, slope = self.line
            return max(0.0, min(open_mm - slope * s.open_count, open_mm - slope * count))
        frac = (count - s.open_count) / (s.closed_count - s.open_count)
        return max(0.0, min(s.stroke_mm, s.stroke_mm * (1.0 - frac)))

    def count_at(self, mm: float) -> float:
        s = self.spec
        if self.line is not None:
            open_mm, slope = self.line
            return (open_mm - mm) / slope
        return s.open_count + (1.0 - mm / s.stroke_mm) * (s.closed_count - s.open_count)

    def speed_counts_s(self, speed_byte: int) -> float:
        lo, hi = self.spec.speed_range_mm_s
        mm_s = lo + (hi - lo) * speed_byte / 255
        if self.line is not None:
            return mm_s / self.line[1]
        return mm_s * (self.spec.closed_count - self.spec.open_count) / self.spec.stroke_mm

    # --- RegisterHandler ---------------------------------------------------------------
    def read(self, function: int, address: int, count: int) -> list[int]:
        if function not in (0x03, 0x04):
            raise ModbusException(1)
        if not (STATUS_BASE <= address and address + count <= STATUS_BASE + BLOCK and count >= 1):
            raise ModbusException(ILLEGAL_ADDRESS)
        regs = self.status_registers()
        if self._no_comm_shown and self.gFLT == 0x09:
            self.gFLT = 0  # shown once, then cleared because traffic is back
        off = address - STATUS_BASE
        return regs[off : off + count]

    def write(self, address: int, values: list[int]) -> None:
        if not (CMD_BASE <= address and address + len(values) <= CMD_BASE + BLOCK):
            raise ModbusException(ILLEGAL_ADDRESS)
        off = address - CMD_BASE
        self.out_regs[off : off + len(values)] = values
        self._apply(Command.from_registers(self.out_regs[:3]))

    def cycle(self) -> None:
        self.advance(self._t)

    def status_registers(self) -> list[int]:
        b0 = self.gACT | self.gGTO << 3 | self.gSTA << 4 | self.gOBJ << 6
        b2 = self.gFLT | self.kFLT << 4
        regs = [b0 << 8, b2 << 8 | self.gPR, round(self.pos) << 8 | self.gCU]
        return regs + [0] * (BLOCK - 3)

    # --- traffic -------------------------------------------------------------------------
    def on_request(self, now: float) -> None:
        """Called before each request is handled: advance time, notice a long silence."""
        if now - self._last_request >= NO_COMM_AFTER_S and self.gACT and self.gFLT == 0:
            self.gFLT = 0x09
            self._no_comm_shown = True
        self._last_request = now
        self.advance(now)

    # --- the state machine --------------------------------------------------------------
    def _apply(self, new: Command) -> None:
        old, self.cmd = self.cmd, new
        if not new.act:
            self._reset()
            if new.gto:
                self.gFLT = 0x07  # an action asked for without rACT
            return
        if not old.act:  # 0 → 1 edge: activation; clears latched faults
            self._reset()
            self.gACT = 1
            self.gSTA = 1
            self._act_start = self._t
            self.gFLT = 0x05 if new.gto else 0
            self._pending_move = new.gto
            return
        if self.gFLT in MAJOR:
            return  # latched until a reset
        if new.atr and not self._releasing:
            self._start_release(new.ard)
            return
        if self.gSTA == 1:  # still activating: the action waits (spec §2.6)
            if new.gto:
                self.gFLT = 0x05
                self._pending_move = True
            return
        self.gGTO = int(new.gto)
        if not new.gto:
            self._moving = False
            self._holding = False
            self.gOBJ = 0
            self.gCU = 0
            return
        fresh = (not old.gto) or new.position != old.position or new.force > old.force
        if fresh or (new.speed != old.speed and self._moving):
            self._start_move()

    def _start_move(self) -> None:
        """Take the command in: echo rPR and show "moving" before the reply (spec §2.7)."""
        if self.minor_until is not None and self.gFLT == 0x08:
            return
        c = self.cmd
        self.gPR = c.position
        self.gGTO = 1
        self._target = float(min(max(c.position, self.spec.open_count), self.spec.closed_count))
        self._speed_byte = c.speed
        self._moving = True
        self._holding = False
        self.gOBJ = 0
        self.gCU = 10

    def _start_release(self, opening: bool) -> None:
        self._releasing = True
        self.gFLT = 0x0B
        self.gGTO = 0
        self._target = float(self.spec.open_count if opening else self.spec.closed_count)
        self._speed_byte = AUTO_RELEASE_SPEED_BYTE
        self._moving = True
        self._holding = False

    def _reset(self) -> None:
        self.gACT = self.gGTO = self.gSTA = self.gOBJ = self.gFLT = 0
        self.gCU = 0
        self._moving = self._holding = self._pending_move = self._releasing = False
        self._act_start = None
        self.minor_until = None

    def advance(self, now: float) -> None:
        dt, self._t = max(0.0, now - self._t), now
        if self.minor_until is not None and now >= self.minor_until:
            self.minor_until = None
            if self.gFLT in (0x08, 0x09):
                self.gFLT = 0
        if self.gSTA == 1 and self._act_start is not None:
            self._advance_activation(now)
            return
        if self._moving:
            self._advance_motion(dt)
        elif self._holding:
            self._advance_holding()

    def _advance_activation(self, now: float) -> None:
        assert self._act_start is not None
        frac = (now - self._act_start) / self.activation_s
        s = self.spec
        if self.activation_hangs:
            frac = min(frac, 0.99)
        if frac < 0.5:  # closing to find the closed stop
            self.pos = s.open_count + (s.closed_count - s.open_count) * min(1.0, frac * 2.5)
        elif frac < 1.0:  # opening again; anything between the fingers is released
            self.pos = s.closed_count - (s.closed_count - s.open_count) * min(
                1.0, (frac - 0.5) * 2.5
            )
        else:
            self.pos = float(s.open_count)
            self._act_start = None
            if self.activation_blocked:
                self.gFLT = 0x0D
                self.gSTA = 0
                return
            self.gSTA = 3
            if self.gFLT == 0x05:
                self.gFLT = 0
            if self._pending_move:
                self._pending_move = False
                self._start_move()
        self.world.set_finger_target(self.opening_mm(s.open_count) / 1000.0)
        self.gCU = 10 if self.gSTA == 1 else 0

    def _advance_motion(self, dt: float) -> None:
        step = self.speed_counts_s(self._speed_byte) * dt
        closing = self._target > self.pos
        if closing:
            free = min(self._target, self.pos + step)
        else:
            free = max(self._target, self.pos - step)
        want_mm = self.opening_mm(free)
        if not closing and self.inner_stop_mm is not None and want_mm >= self.inner_stop_mm:
            self.pos = self.count_at(self.inner_stop_mm)
            self._contact(1)
            return
        self.world.set_finger_target(want_mm / 1000.0)
        got_mm = self.world.finger_opening() * 1000.0
        # Blocked = behind the world's own servo set-point, not behind ``want_mm``: the world
        # only starts on ``want_mm`` at its next step, and this ramp moves once per request --
        # at 50 mm/s and a 100 Hz poll that is 0.5 mm, the tolerance itself, and more when the
        # polls come late on a busy host. Then fingers that were merely late read as stopped: a
        # battery trial's grasp "found" an object at its 15.4 mm pre-grasp opening, lost it
        # (gOBJ 3) as the fingers moved on, and ended 'reached' at 15.4 mm without the part.
        if closing and got_mm > self.world.finger_setpoint() * 1000.0 + CONTACT_TOLERANCE_MM:
            # The motor keeps pushing towards rPR; the world says where the fingers stay.
            self.world.set_finger_target(self.opening_mm(self._target) / 1000.0)
            self.pos = self.count_at(self.world.finger_opening() * 1000.0)
            self._contact(2)
            return
        self.pos = free
        if free == self._target:
            self._moving = False
            self.gCU = 0
            if self._releasing:
                self._releasing = False
                self.gFLT = 0x0F
                return
            self.gOBJ = 3

    def _contact(self, gobj: int) -> None:
        self._moving = False
        if self._releasing:
            self._releasing = False
            self.gFLT = 0x0F
            return
        self._holding = True
        self.gOBJ = gobj
        self.gCU = 10 + round(self.cmd.force * 0.3)

    def _advance_holding(self) -> None:
        """The motor keeps pushing towards rPR and gPO follows the fingers (a squeeze of the
        pads moves them a little); only fingers that reach rPR have lost the object (spec
        §2.4: gOBJ 3, "at requested position ... object lost or dropped"). A real 2F keeps
        gOBJ 2 while the pads give: a fake that called 0.5 mm of squeeze a loss reported the
        card lost in the grasp on a busy host (fingers late to close, the squeeze after)."""
        if self.gOBJ != 2:
            return
        got_mm = self.world.finger_opening() * 1000.0
        s = self.spec
        self.pos = min(max(self.count_at(got_mm), s.open_count), s.closed_count)
        if got_mm <= self.opening_mm(self._target) + CONTACT_TOLERANCE_MM:
            self._holding = False
            self.gOBJ = 3  # object lost or dropped (spec §2.4)
            self.gCU = 0

    # --- fault hooks ---------------------------------------------------------------------
    def inject_fault(self, code: int, duration_s: float | None = None) -> None:
        """Raise gFLT ``code``: major codes latch (and stop the fingers) until a reset; minor
        ones (0x08, 0x09) clear after ``duration_s`` (or at the next reset)."""
        self.gFLT = code
        if code in MAJOR:
            self._moving = False
            self._holding = False
            self.gGTO = 0 if code in (0x0B, 0x0F) else self.gGTO
        elif duration_s is not None:
            self.minor_until = self._t + duration_s
        else:
            self.minor_until = float("inf")
