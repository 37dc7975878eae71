"""FT 300 stream decoder and Modbus frames: spec examples, resync, CRC errors, speed-free."""

from __future__ import annotations

import random

from hypothesis import given, settings
from hypothesis import strategies as st

from sdi_hw.drivers.robotiq.errors import ModbusReplyError
from sdi_hw.drivers.robotiq.ft300_codec import (
    HEADER,
    StreamDecoder,
    crc16,
    decode_firmware,
    decode_serial,
    encode_frame,
    find_reply,
    parse_read_reply,
    read_holding_request,
    start_stream_ack,
    start_stream_request,
)

SPEC_FRAME = bytes.fromhex("20 4E 96 00 B0 FF 7C FC 32 00 EC FF 0A 00 D6 A9")


def test_crc_check_values():
    assert crc16(bytes.fromhex("09 03 07 D0 00 01")).to_bytes(2, "little") == b"\x85\xcf"
    assert crc16(bytes.fromhex("09 03 00 B4 00 01")).to_bytes(2, "little") == b"\xc5\x64"


def test_modbus_frames_match_spec():
    assert read_holding_request(9, 180, 6) == bytes.fromhex("09 03 00 B4 00 06 84 A6")
    assert read_holding_request(9, 500, 3) == bytes.fromhex("09 03 01 F4 00 03 44 8D")
    assert read_holding_request(9, 510, 4) == bytes.fromhex("09 03 01 FE 00 04 25 4D")
    assert read_holding_request(9, 514, 1) == bytes.fromhex("09 03 02 02 00 01 25 3A")
    assert start_stream_request(9) == bytes.fromhex("09 10 01 9A 00 01 02 02 00 CD CA")
    assert start_stream_ack(9) == bytes.fromhex("09 10 01 9A 00 01 21 52")


def test_spec_example_frame():
    d = StreamDecoder()
    (frame,) = d.feed(SPEC_FRAME)
    assert frame.wrench() == (1.5, -0.8, -9.0, 0.05, -0.02, 0.01)
    assert encode_frame(frame.counts) == SPEC_FRAME
    assert d.crc_errors == 0 and d.skipped_bytes == 0


def test_resync_from_mid_frame():
    d = StreamDecoder()
    data = SPEC_FRAME[7:] + SPEC_FRAME * 3
    frames = d.feed(data)
    assert len(frames) == 3
    assert d.skipped_bytes == 9 and d.crc_errors == 0


def test_header_inside_data_is_not_a_frame():
    # Fx = 200.00 N is 0x4E20: bytes 20 4E right after the real header.
    tricky = encode_frame((20000, 20000, 0, 0, 0, 0))
    assert tricky.count(HEADER) >= 2
    d = StreamDecoder()
    # Start inside the first frame, just before the false header in the payload.
    frames = d.feed(tricky[2:] + tricky * 4)
    assert [f.counts[0] for f in frames] == [20000] * 4
    assert d.crc_errors >= 1  # the false header was tried and rejected


def test_crc_errors_are_counted_and_dropped():
    good = encode_frame((100, 200, 300, 4, 5, 6))
    bad = good[:14] + bytes([good[14] ^ 1, good[15]])
    d = StreamDecoder()
    frames = d.feed(good + bad + good + bad + bad + good)
    assert len(frames) == 3 and all(f.counts == (100, 200, 300, 4, 5, 6) for f in frames)
    assert d.crc_errors == 3


def test_dropped_bytes_lose_one_frame_only():
    f = [encode_frame((i, -i, 2 * i, 0, 0, i)) for i in range(1, 6)]
    d = StreamDecoder()
    frames = d.feed(f[0] + f[1][:5] + f[1][8:] + f[2] + f[3] + f[4])
    assert [fr.counts[0] for fr in frames] == [1, 3, 4, 5]


def test_split_header_across_reads():
    d = StreamDecoder()
    assert d.feed(SPEC_FRAME[:1]) == []
    assert len(d.feed(SPEC_FRAME[1:])) == 1


@settings(max_examples=60, deadline=None)
@given(
    values=st.lists(st.tuples(*[st.integers(-32768, 32767)] * 6), min_size=1, max_size=30),
    cuts=st.lists(st.integers(1, 40), min_size=1, max_size=40),
    junk=st.binary(max_size=20),
)
def test_any_split_of_any_stream_decodes_every_frame(values, cuts, junk):
    """Whatever the values (header bytes included) and read sizes, all frames come out."""
    stream = junk + b"".join(encode_frame(v) for v in values)
    d = StreamDecoder()
    out, i, k = [], 0, 0
    while i < len(stream):
        n = cuts[k % len(cuts)]
        out += d.feed(stream[i : i + n])
        i, k = i + n, k + 1
    got = [f.counts for f in out]
    # Junk in front may by chance hold a valid-looking frame; the real ones all come, in order.
    assert got[-len(values) :] == list(values)


def test_random_corruption_never_passes_a_bad_frame():
    rng = random.Random(4)
    frames = [encode_frame(tuple(rng.randint(-32768, 32767) for _ in range(6))) for _ in range(500)]
    stream = bytearray(b"".join(frames))
    for _ in range(200):
        stream[rng.randrange(len(stream))] ^= 1 << rng.randrange(8)
    valid = {f[2:14] for f in frames}
    d = StreamDecoder()
    out = d.feed(bytes(stream))
    assert d.crc_errors > 0
    assert len(out) > 300
    assert all(encode_frame(f.counts)[2:14] in valid for f in out)


def test_modbus_reply_parsing():
    body = bytes([9, 3, 6, 0x46, 0x54, 0x53, 0x01, 0x00, 0x04])
    reply = body + crc16(body).to_bytes(2, "little")
    buf = b"\xff\xff\xff" + reply
    start, n = find_reply(buf, 9, 3)
    regs = parse_read_reply(buf[start : start + n], 9, 3)
    assert decode_firmware(regs) == "FTS-1.0.4"
    assert decode_serial([0x4654, 0x5300, 1234, 0]) == "FTS-1234"
    assert decode_serial([0x4654, 0x5300, 0, 0]) == "UNKNOWN"
    exc = bytes([9, 0x83, 2])
    exc += crc16(exc).to_bytes(2, "little")
    start, n = find_reply(exc, 9, 3)
    try:
        parse_read_reply(exc[start : start + n], 9, 3)
    except ModbusReplyError as e:
        assert "exception 2" in str(e)
    else:
        raise AssertionError("exception reply accepted")
