"""RTDE codec: the spec's exact bytes, both directions of every package, v1 layouts, round trips
with random chunking, and malformed input raising ``ProtocolError``."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sdi_hw.drivers.ur.errors import ProtocolError
from sdi_hw.drivers.ur.rtde import codec
from sdi_hw.drivers.ur.rtde.codec import (
    ControllerVersion,
    PackageType,
    Recipe,
    SetupReply,
    TextMessage,
)

H = bytes.fromhex


# --- golden bytes from the spec (§1.2, §1.4, §6.1) ----------------------------------------


def test_protocol_version_request_and_reply_bytes() -> None:
    assert codec.encode_protocol_version_request(2) == H("0005560002")
    assert codec.encode_accepted_reply(PackageType.REQUEST_PROTOCOL_VERSION, True) == H("00045601")
    ptype, payload = codec.decode_package(H("00045601"))
    assert ptype == PackageType.REQUEST_PROTOCOL_VERSION
    assert codec.decode_accepted_reply(payload) is True
    assert codec.decode_protocol_version_request(codec.decode_package(H("0005560002"))[1]) == 2


def test_controller_version_bytes() -> None:
    assert codec.encode_controller_version_request() == H("000376")
    reply = H("001376000000050000000b000000010001a71e")
    ptype, payload = codec.decode_package(reply)
    v = codec.decode_controller_version_reply(payload)
    assert (ptype, v) == (PackageType.GET_URCONTROL_VERSION, ControllerVersion(5, 11, 1, 108318))
    assert str(v) == "5.11.1.108318"
    assert v.max_frequency_hz == 500.0
    assert ControllerVersion(3, 15, 7, 1).max_frequency_hz == 125.0
    assert codec.encode_controller_version_reply(v) == reply


def test_start_pause_bytes() -> None:
    assert codec.encode_start_request() == H("000353")
    assert codec.encode_pause_request() == H("000350")
    assert codec.encode_accepted_reply(PackageType.CONTROL_PACKAGE_START, True) == H("00045301")
    assert codec.encode_accepted_reply(PackageType.CONTROL_PACKAGE_PAUSE, True) == H("00045001")


def test_frequency_encoding() -> None:
    out = codec.encode_setup_outputs_request(["timestamp"], 500.0)
    assert out[3:11] == H("407F400000000000")
    out = codec.encode_setup_outputs_request(["timestamp"], 125.0)
    assert out[3:11] == H("405F400000000000")
    assert out[11:] == b"timestamp"


def test_clear_command_data_package_bytes() -> None:
    recipe = Recipe(4, ("input_int_register_0",), ("INT32",))
    assert codec.encode_data_package(recipe, [0]) == H("0008550400000000")


# --- setup requests and replies -----------------------------------------------------------


def test_setup_outputs_both_directions_v2() -> None:
    names = ["timestamp", "actual_TCP_pose"]
    req = codec.encode_setup_outputs_request(names, 125.0)
    ptype, payload = codec.decode_package(req)
    assert ptype == PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS
    parsed = codec.decode_setup_outputs_request(payload)
    assert parsed.names == tuple(names) and parsed.frequency_hz == 125.0
    rep = codec.encode_setup_outputs_reply(SetupReply(1, ("DOUBLE", "VECTOR6D")))
    assert rep == pkg_bytes("O", b"\x01DOUBLE,VECTOR6D")
    assert codec.decode_setup_outputs_reply(codec.decode_package(rep)[1]) == SetupReply(
        1, ("DOUBLE", "VECTOR6D")
    )


def test_setup_outputs_v1_has_no_frequency_and_no_recipe_id() -> None:
    req = codec.encode_setup_outputs_request(["timestamp"], 125.0, codec.PROTOCOL_V1)
    assert req == pkg_bytes("O", b"timestamp")
    assert codec.decode_setup_outputs_request(b"timestamp", codec.PROTOCOL_V1).names == (
        "timestamp",
    )
    assert codec.decode_setup_outputs_reply(b"DOUBLE", codec.PROTOCOL_V1) == SetupReply(
        0, ("DOUBLE",)
    )
    rep = codec.encode_setup_outputs_reply(SetupReply(0, ("DOUBLE",)), codec.PROTOCOL_V1)
    assert rep == pkg_bytes("O", b"DOUBLE")


def test_trailing_comma_of_ur_rtde_is_ignored() -> None:
    payload = struct.pack(">d", 500.0) + b"timestamp,actual_TCP_pose,"
    assert codec.decode_setup_outputs_request(payload).names == ("timestamp", "actual_TCP_pose")


def test_setup_inputs_and_markers() -> None:
    req = codec.encode_setup_inputs_request(["input_int_register_24", "input_double_register_24"])
    assert req == pkg_bytes("I", b"input_int_register_24,input_double_register_24")
    assert codec.decode_setup_inputs_request(codec.decode_package(req)[1]) == (
        "input_int_register_24",
        "input_double_register_24",
    )
    reply = codec.decode_setup_inputs_reply(b"\x00INT32,IN_USE")
    assert reply.missing(["a", "b"], codec.IN_USE) == ["b"]
    reply = codec.decode_setup_inputs_reply(b"\x00NOT_FOUND,DOUBLE")
    assert reply.missing(["a", "b"], codec.NOT_FOUND) == ["a"]
    rep = codec.encode_setup_inputs_reply(SetupReply(3, ("INT32",)))
    assert rep == pkg_bytes("I", b"\x03INT32")


@pytest.mark.parametrize("bad", ["", "a,b", "naïve"])
def test_invalid_names_refused(bad: str) -> None:
    with pytest.raises(ValueError):
        codec.encode_setup_inputs_request([bad])


def test_name_list_limit() -> None:
    with pytest.raises(ValueError, match="2048"):
        codec.encode_setup_inputs_request(["x" * 100] * 30)


# --- text messages ------------------------------------------------------------------------


def test_text_message_v2_layout() -> None:
    msg = TextMessage("hi", "src", codec.MessageLevel.WARNING)
    data = codec.encode_text_message(msg)
    assert data == pkg_bytes("M", b"\x02hi\x03src\x02")
    assert codec.decode_text_message(codec.decode_package(data)[1]) == msg


def test_text_message_v1_layout() -> None:
    msg = TextMessage("hello world", "", codec.MessageLevel.ERROR)
    data = codec.encode_text_message(msg, codec.PROTOCOL_V1)
    assert data == pkg_bytes("M", b"\x01hello world")
    assert codec.decode_text_message(b"\x01hello world", codec.PROTOCOL_V1) == msg


@pytest.mark.parametrize("payload", [b"", b"\x05ab", b"\x02hi\x05s", b"\x02hi\x01s\x03extra"])
def test_text_message_v2_malformed(payload: bytes) -> None:
    with pytest.raises(ProtocolError):
        codec.decode_text_message(payload)


# --- data packages and recipes ------------------------------------------------------------


ALL_TYPES = tuple(codec.TYPE_FORMATS)


def test_every_type_round_trips() -> None:
    values = [
        True,
        200,
        4_000_000_000,
        2**63,
        -5,
        1.5,
        (1.0, 2.0, 3.0),
        (0.5,) * 6,
        (-1,) * 6,
        (7,) * 6,
    ]
    recipe = Recipe(2, tuple(f"v{i}" for i in range(len(ALL_TYPES))), ALL_TYPES)
    data = codec.encode_data_package(recipe, values)
    assert len(data) == 3 + 1 + recipe.size
    assert recipe.size == 1 + 1 + 4 + 8 + 4 + 8 + 24 + 48 + 24 + 24
    ptype, payload = codec.decode_package(data)
    assert ptype == PackageType.DATA_PACKAGE
    assert codec.decode_data_package(payload, recipe) == tuple(values)


def test_v1_data_package_has_no_recipe_id() -> None:
    recipe = Recipe(1, ("timestamp",), ("DOUBLE",))
    data = codec.encode_data_package(recipe, [2.0], with_id=False)
    assert data == pkg_bytes("U", struct.pack(">d", 2.0))
    assert codec.decode_data_package(data[3:], recipe, with_id=False) == (2.0,)


def test_data_package_wrong_length_or_recipe() -> None:
    recipe = Recipe(1, ("timestamp",), ("DOUBLE",))
    with pytest.raises(ProtocolError, match="expected 8"):
        codec.decode_data_package(b"\x01" + b"\x00" * 7, recipe)
    with pytest.raises(ProtocolError, match="recipe 9"):
        codec.decode_data_package(b"\x09" + b"\x00" * 8, recipe)
    with pytest.raises(ProtocolError):
        codec.decode_data_package(b"", recipe)


def test_recipe_rejects_bad_values() -> None:
    recipe = Recipe(1, ("q", "i"), ("VECTOR6D", "INT32"))
    with pytest.raises(ValueError):
        recipe.pack([(1.0,) * 5, 1])
    with pytest.raises(ValueError):
        recipe.pack([(1.0,) * 6, 2**40])
    with pytest.raises(ValueError):
        Recipe(1, ("a",), ("NOT_FOUND",))


# --- framing ------------------------------------------------------------------------------


def pkg_bytes(ptype: str, payload: bytes) -> bytes:
    return struct.pack(">HB", 3 + len(payload), ord(ptype)) + payload


def test_framer_rejects_short_size_and_unknown_type() -> None:
    with pytest.raises(ProtocolError, match="smaller than its header"):
        codec.Framer().feed(H("000155"))
    with pytest.raises(ProtocolError, match="unknown RTDE package type 0x5a"):
        codec.Framer().feed(H("00045a00"))
    with pytest.raises(ProtocolError):
        codec.decode_package(H("000556"))
    with pytest.raises(ProtocolError):
        codec.decode_package(H("00"))


_package = st.one_of(
    st.builds(codec.encode_protocol_version_request, st.sampled_from([1, 2])),
    st.just(codec.encode_controller_version_request()),
    st.builds(
        lambda t: codec.encode_text_message(TextMessage(t, "x", 3)),
        st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=40),
    ),
    st.builds(
        lambda names, f: codec.encode_setup_outputs_request(names, f),
        st.lists(st.from_regex(r"[a-z_]{1,12}", fullmatch=True), min_size=1, max_size=5),
        st.floats(1, 500),
    ),
    st.builds(
        lambda vals: codec.encode_data_package(Recipe(1, ("a", "b"), ("DOUBLE", "INT32")), vals),
        st.tuples(st.floats(allow_nan=False), st.integers(-(2**31), 2**31 - 1)),
    ),
    st.just(codec.encode_start_request()),
    st.just(codec.encode_pause_request()),
)


@settings(max_examples=150, deadline=None)
@given(packages=st.lists(_package, min_size=1, max_size=12), data=st.data())
def test_framer_reassembles_any_chunking(packages: list[bytes], data: st.DataObject) -> None:
    stream = b"".join(packages)
    cuts = sorted(data.draw(st.sets(st.integers(0, len(stream)), max_size=10)))
    chunks = [stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)]
    framer = codec.Framer()
    out: list[tuple[int, bytes]] = []
    for chunk in chunks:
        out.extend(framer.feed(chunk))
    assert out == [codec.decode_package(p) for p in packages]
    assert framer.pending == 0


@settings(max_examples=100, deadline=None)
@given(
    values=st.tuples(
        st.floats(allow_nan=False),
        st.tuples(*[st.floats(allow_nan=False)] * 6),
        st.integers(-(2**31), 2**31 - 1),
        st.integers(0, 2**32 - 1),
        st.booleans(),
        st.integers(0, 2**64 - 1),
    )
)
def test_recipe_round_trip(values: tuple) -> None:
    recipe = Recipe(7, tuple("abcdef"), ("DOUBLE", "VECTOR6D", "INT32", "UINT32", "BOOL", "UINT64"))
    payload = codec.decode_package(codec.encode_data_package(recipe, values))[1]
    assert codec.decode_data_package(payload, recipe) == values
