"""The 2F fake while it holds an object (spec §2.4): gOBJ stays 2 ("object detected while
closing") while the pads give under the grip -- gPO follows the fingers -- and turns 3
("at requested position: object lost or dropped") only when the fingers reach rPR, as the 2F
does once the object has gone. A fake that called 0.5 mm of squeeze a loss made the executive's
watcher report the card lost in the grasp on a busy host."""

from __future__ import annotations

from sdi_hw.config.robotiq import GRIPPER_MODELS
from sdi_hw.fakes.robotiq.gripper_model import GripperModel


class FingerWorld:
    """Fingers that follow the target at once, stopped by an object of ``object_mm``."""

    def __init__(self, object_mm: float | None) -> None:
        self.object_mm = object_mm
        self.target_m = 0.085
        self.squeeze_mm = 0.0

    def set_finger_target(self, opening_m: float) -> None:
        self.target_m = opening_m

    def finger_setpoint(self) -> float:
        return self.target_m

    def finger_opening(self) -> float:
        o = self.target_m * 1000.0
        if self.object_mm is not None:
            o = max(o, self.object_mm - self.squeeze_mm)
        return o / 1000.0


def gripping(world: FingerWorld) -> tuple[GripperModel, list[float]]:
    model = GripperModel(world, GRIPPER_MODELS["2F-85"], activation_s=0.1, now=0.0)  # type: ignore[arg-type]
    clock = [0.0]
    model.write(1000, [0x0100, 0, 0])  # rACT
    clock[0] += 0.2
    model.advance(clock[0])
    model.write(1000, [0x0900, 255, 0xFF40])  # rACT | rGTO, close fully, fast, some force
    for _ in range(200):
        clock[0] += 0.01
        model.advance(clock[0])
    return model, clock


def status(model: GripperModel) -> tuple[int, int]:
    regs = model.status_registers()
    return (regs[0] >> 8) >> 6 & 3, regs[2] >> 8  # gOBJ, gPO


def test_the_squeeze_of_the_pads_is_no_loss_and_the_position_follows() -> None:
    world = FingerWorld(object_mm=5.0)
    model, clock = gripping(world)
    gobj, held_po = status(model)
    assert gobj == 2
    world.squeeze_mm = 1.2  # the pads give more than the contact tolerance
    clock[0] += 0.01
    model.advance(clock[0])
    gobj, po = status(model)
    assert gobj == 2 and po > held_po  # still held; the fingers a little further closed


def test_fingers_that_close_to_the_request_have_lost_the_object() -> None:
    world = FingerWorld(object_mm=5.0)
    model, clock = gripping(world)
    assert status(model)[0] == 2
    world.object_mm = None  # it slipped out: the fingers close on to rPR
    clock[0] += 0.01
    model.advance(clock[0])
    gobj, po = status(model)
    assert gobj == 3 and po == GRIPPER_MODELS["2F-85"].closed_count
