"""2F register codec: the spec's example frames, every fault code, the stroke mapping."""

from __future__ import annotations

import struct

import pytest

from sdi_hw.config.robotiq import GRIPPER_MODELS
from sdi_hw.drivers.robotiq import errors as E
from sdi_hw.drivers.robotiq.gripper_codec import (
    Activation,
    ObjectStatus,
    StrokeMap,
    decode_status,
    encode_command,
    force_byte,
    speed_byte,
)


def regs(hex_reply: str) -> list[int]:
    """Registers from a spec reply frame ``09 04 06 ... CRC``."""
    frame = bytes.fromhex(hex_reply)
    n = frame[2] // 2
    return list(struct.unpack_from(f">{n}H", frame, 3))


def test_status_examples_from_spec():
    moving = decode_status(regs("09 04 06 39 00 00 FF 0E 0A B6 6D"))
    assert (moving.gACT, moving.gGTO, moving.gSTA, moving.gOBJ) == (1, 1, Activation.COMPLETE, 0)
    assert (moving.gPR, moving.gPO, moving.gCU, moving.current_ma) == (255, 14, 10, 100.0)
    obj = decode_status(regs("09 04 06 B9 00 00 FF BD 00 5C 9A"))
    assert obj.gOBJ == ObjectStatus.CONTACT_CLOSING and obj.gPO == 189
    opened = decode_status(regs("09 04 06 F9 00 00 00 03 00 13 CA"))
    assert opened.gOBJ == ObjectStatus.AT_POSITION and opened.gPO == 3 and opened.activated


def test_fault_nibbles_are_split():
    st = decode_status([0x3100, 0xC500 | 0x12, 0])
    assert st.gFLT == 0x5 and st.kFLT == 0xC and st.gPR == 0x12


def test_command_encoding_matches_spec_frames():
    # "close, full speed and force": 09 00 | 00 FF | FF FF
    assert encode_command(act=True, gto=True, position=255, speed=255, force=255) == [
        0x0900,
        0x00FF,
        0xFFFF,
    ]
    assert encode_command(act=True, gto=True, position=128, speed=128, force=64) == [
        0x0900,
        0x0080,
        0x8040,
    ]
    assert encode_command(act=False) == [0, 0, 0]
    assert encode_command(act=True) == [0x0100, 0, 0]
    assert encode_command(act=True, atr=True, ard=True)[0] == 0x3100
    with pytest.raises(E.GripperCommandError):
        encode_command(act=True, position=256)


@pytest.mark.parametrize("code", [0x05, 0x07, 0x08, 0x09, 0x0A, 0x0B, 0x0C, 0x0D, 0x0E, 0x0F])
def test_every_fault_code_has_a_typed_error(code):
    st = decode_status([0x3900, code << 8, 0])
    err = st.fault()
    assert isinstance(err, E.GripperFault) and type(err) is not E.GripperFault
    assert err.code == code
    assert f"0x{code:02X}" in str(err) and err.meaning in str(err)
    assert isinstance(err, E.GripperMajorFault) == (code >= 0x0A)
    assert st.major_fault == (code >= 0x0A)


def test_no_fault_and_unknown_fault():
    assert decode_status([0x3100, 0, 0]).fault() is None
    err = E.gripper_fault(0x03)
    assert type(err) is E.GripperFault and err.code == 3
    ctl = E.controller_fault(0xC)
    assert "emergency stop" in str(ctl)


def test_nominal_stroke_round_trip():
    spec = GRIPPER_MODELS["2F-85"]
    m = StrokeMap.for_model(spec)
    assert m.to_mm(spec.open_count) == pytest.approx(85.0)
    assert m.to_mm(spec.closed_count) == pytest.approx(0.0)
    assert m.to_mm(255) == pytest.approx(0.0)  # beyond the closed stop clamps
    for mm in (0.0, 10.0, 42.5, 85.0):
        assert m.to_mm(m.to_count(mm)) == pytest.approx(mm, abs=0.4)
    with pytest.raises(E.GripperCommandError):
        m.to_count(86.0)


def test_calibrated_stroke_is_piecewise_linear():
    m = StrokeMap([(5, 84.0), (100, 50.0), (228, 1.0)])
    assert m.to_mm(100) == pytest.approx(50.0)
    assert m.to_mm(52) == pytest.approx(84.0 - 34.0 * 47 / 95)
    assert m.to_count(50.0) == 100
    with pytest.raises(ValueError):
        StrokeMap([(5, 10.0), (100, 50.0)])  # opening must fall with count
    with pytest.raises(ValueError):
        StrokeMap([(5, 10.0)])


def test_a_width_the_calibrated_fingers_cannot_reach_goes_to_the_end_stop():
    """A calibrated line whose fingertips stay 1.5 mm apart at the closed stop (issue 15's
    seed 1): "closed" (0 mm, what the executive asks for) is the closed stop's count, and a
    width of the datasheet's stroke past the line's open end is the open stop's; widths off
    the datasheet's stroke are still refused."""
    spec = GRIPPER_MODELS["2F-85"]
    m = StrokeMap.for_model(spec, [(3, 84.7), (230, 1.49)])
    assert m.to_count(0.0) == spec.closed_count
    assert m.to_count(1.49) == spec.closed_count
    assert m.to_count(85.0) == spec.open_count
    assert m.to_count(20.0) == round(3 + (84.7 - 20.0) / (84.7 - 1.49) * 227)
    wide = StrokeMap.for_model(spec, [(3, 85.4), (230, -1.4)])
    assert wide.to_count(85.4) == spec.open_count  # the line's own range stays commandable
    for bad in (-0.5, 85.5):
        with pytest.raises(E.GripperCommandError):
            m.to_count(bad)


def test_speed_and_force_bytes_per_model():
    s85, s140 = GRIPPER_MODELS["2F-85"], GRIPPER_MODELS["2F-140"]
    assert speed_byte(s85, 20.0) == 0 and speed_byte(s85, 150.0) == 255
    assert speed_byte(s140, 250.0) == 255
    assert force_byte(s85, 235.0) == 255 and force_byte(s140, 10.0) == 0
    with pytest.raises(E.GripperCommandError):
        speed_byte(s85, 200.0)
    with pytest.raises(E.GripperCommandError):
        force_byte(s85, 5.0)
