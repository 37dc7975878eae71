"""The fake's RTDE codec and variable table: exact bytes from the spec, framing, bad input."""

from __future__ import annotations

import struct

import pytest

from sdi_hw.fakes.ur import rtde_codec as rc
from sdi_hw.fakes.ur import variables
from sdi_hw.fakes.ur.errors import RTDECodecError


def test_replies_match_the_spec_bytes():
    assert rc.encode_accepted(rc.REQUEST_PROTOCOL_VERSION, True) == bytes.fromhex("00045601")
    assert rc.encode_version(5, 11, 1, 108318) == bytes.fromhex(
        "0013 76 00000005 0000000b 00000001 0001a71e"
    )
    assert rc.encode_accepted(rc.START, True) == bytes.fromhex("00045301")
    assert rc.encode_accepted(rc.PAUSE, True) == bytes.fromhex("00045001")


def test_protocol_request_and_frequency_decode():
    assert rc.decode_protocol_request(bytes.fromhex("0002")) == 2
    freq, names = rc.decode_setup_outputs(
        bytes.fromhex("407F400000000000") + b"timestamp,actual_TCP_pose,", 2
    )
    assert freq == 500.0
    assert names == ["timestamp", "actual_TCP_pose"]  # ur_rtde's trailing comma ignored
    with pytest.raises(RTDECodecError):
        rc.decode_protocol_request(b"\x02")


def test_reader_cuts_split_and_joined_packages():
    a = rc.pack(rc.START)
    b = rc.pack(rc.DATA_PACKAGE, b"\x01" + struct.pack(">i", 7))
    reader = rc.PackageReader()
    stream = a + b + a
    got = []
    for i in range(len(stream)):  # one byte at a time
        got += reader.feed(stream[i : i + 1])
    assert [p.type for p in got] == [rc.START, rc.DATA_PACKAGE, rc.START]
    assert rc.PackageReader().feed(a + b + a)[1].payload == b"\x01\x00\x00\x00\x07"


@pytest.mark.parametrize(
    ("data", "why"), [(b"\x00\x01U", "smaller than"), (b"\x00\x05Z\x00\x00", "unknown package")]
)
def test_reader_rejects_broken_headers(data, why):
    with pytest.raises(RTDECodecError, match=why):
        rc.PackageReader().feed(data)


def test_text_message_layouts_v1_and_v2():
    v2 = rc.encode_text_message("hi", rc.ERROR, "RTDE", 2)
    assert v2 == bytes.fromhex("000c4d") + b"\x02hi\x04RTDE\x01"
    assert rc.decode_text_message(v2[3:], 2) == ("hi", "RTDE", rc.ERROR)
    v1 = rc.encode_text_message("hi", rc.WARNING, "RTDE", 1)
    assert v1 == bytes.fromhex("00064d02") + b"hi"
    assert rc.decode_text_message(v1[3:], 1) == ("hi", "", rc.WARNING)
    with pytest.raises(RTDECodecError):
        rc.decode_text_message(b"\x05ab", 2)


def test_recipe_struct_sizes_and_round_trip():
    types = ["DOUBLE", "VECTOR6D", "INT32", "UINT32", "VECTOR6INT32", "BOOL", "UINT64", "VECTOR3D"]
    st = rc.recipe_struct(types)
    assert st.size == 8 + 48 + 4 + 4 + 24 + 1 + 8 + 24
    vals = [1.5, [1.0, 2, 3, 4, 5, 6], -3, 7, [253] * 6, True, 2**40, [0.1, 0.2, 0.3]]
    flat = rc.flatten(types, vals)
    assert rc.unflatten(types, st.unpack(st.pack(*flat))) == vals


def test_variable_table_types_and_version_gating():
    assert variables.output_type("actual_TCP_pose", 5) == "VECTOR6D"
    assert variables.output_type("joint_mode", 5) == "VECTOR6INT32"
    assert variables.output_type("runtime_state", 5) == "UINT32"
    assert variables.output_type("output_int_register_47", 5) == "INT32"
    assert variables.output_type("ft_raw_wrench", 5) == "VECTOR6D"
    assert variables.output_type("ft_raw_wrench", 3) == "NOT_FOUND"
    assert variables.output_type("no_such_thing", 5) == "NOT_FOUND"
    assert variables.input_type("input_double_register_24", 5) == "DOUBLE"
    assert variables.input_type("speed_slider_fraction", 5) == "DOUBLE"
    assert variables.input_type("actual_q", 5) == "NOT_FOUND"  # outputs are not inputs
