"""The control protocol: every request decodes, every bad line is a ``ProtocolError`` with the
right code and a reason, replies round-trip, and ``sdi start``'s overrides give the same
scenario as ``sdi run``'s flags."""

from __future__ import annotations

import argparse

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sdi_hw.cli.control import add_arguments as add_control_arguments
from sdi_hw.cli.control import overrides_from_args
from sdi_hw.cli.scenario_args import add_scenario_arguments, scenario_from_args
from sdi_hw.errors import ConfigError
from sdi_hw.service import protocol as p
from sdi_hw.service.errors import ProtocolError
from sdi_hw.service.scenario import scenario_for
from sdi_hw.service.status import CellStatus, RunInfo, ServiceInfo, Status

pytestmark = pytest.mark.timeout(30)


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        (b'{"op":"status"}', p.StatusRequest()),
        (b'{"op":"status","v":1,"id":7}\n', p.StatusRequest(id=7)),
        (b'{"op":"start"}', p.Start()),
        (
            b'{"op":"start","scenario":"lid","overrides":{"delta0_mm":"auto","mu_g":0.1}}',
            p.Start(scenario="lid", overrides=p.Overrides(delta0_mm="auto", mu_g=0.1)),
        ),
        (b'{"op":"abort","reason":"door opened"}', p.Abort(reason="door opened")),
        (b'{"op":"retry","id":"a"}', p.Retry(id="a")),
        (b'{"op":"recover"}', p.Recover()),
        (b'{"op":"watch"}', p.Watch()),
    ],
)
def test_every_request_decodes(line: bytes, expected: p.AnyRequest) -> None:
    assert p.decode_request(line) == expected


@pytest.mark.parametrize(
    ("line", "code", "words"),
    [
        (b"status", p.MALFORMED, "not JSON"),
        (b'{"op":"status"', p.MALFORMED, "not JSON"),
        (b"[1, 2]", p.MALFORMED, "expected a JSON object, got list"),
        (b'{"op":"bogus","id":3}', p.UNKNOWN_OP, "unknown op 'bogus': the ops are status, start"),
        (b'{"id":3}', p.UNKNOWN_OP, 'no "op"'),
        (b'{"op":["status"]}', p.UNKNOWN_OP, "unknown op"),
        (b'{"op":"abort","v":2}', p.VERSION, "speaks protocol 1, the request says 2"),
        (b'{"op":"abort","force":true}', p.INVALID, "unknown field `force`"),
        (b'{"op":"start","overrides":{"lenth_mm":1}}', p.INVALID, "`lenth_mm` - at `$.overrides`"),
        (b'{"op":"start","overrides":{"delta0_mm":"x"}}', p.INVALID, "$.overrides.delta0_mm"),
        (b'{"op":"start","scenario":3}', p.INVALID, "Expected `str | null`, got `int`"),
    ],
)
def test_a_bad_line_names_what_is_wrong(line: bytes, code: str, words: str) -> None:
    with pytest.raises(ProtocolError) as exc:
        p.decode_request(line)
    assert exc.value.code == code
    assert words in exc.value.reason
    if b'"id":3' in line:
        assert exc.value.rid == 3  # the error reply can still echo the id


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_no_line_raises_anything_but_a_protocol_error(line: bytes) -> None:
    try:
        p.decode_request(line)
    except ProtocolError as exc:
        assert exc.code in p.ERROR_CODES and exc.reason


@settings(max_examples=100, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(["op", "v", "id", "scenario", "overrides", "reason", "x"]),
        st.none() | st.booleans() | st.integers() | st.text(max_size=8) | st.sampled_from(p.OPS),
    )
)
def test_no_object_raises_anything_but_a_protocol_error(obj: dict[str, object]) -> None:
    try:
        req = p.decode_request(msgspec.json.encode(obj))
    except ProtocolError as exc:
        assert exc.code in p.ERROR_CODES
    else:
        assert obj["op"] in p.OPS and isinstance(req, p.Request)


def test_replies_round_trip_as_one_line_each() -> None:
    status = Status(
        service=ServiceInfo(
            state="ready",
            pid=1,
            version="0",
            protocol=1,
            socket="/s",
            records_dir="/r",
            uptime_s=1.0,
        ),
        cell=CellStatus(state="idle", run=RunInfo(id="r1", scenario="card", state="tilt")),
    )
    for reply in (
        p.Ok(op="status", data=status, id=4),
        p.Error(code=p.REFUSED, reason="retry refused: …", op="retry"),
        p.Update(data=status),
    ):
        line = p.encode(reply)
        assert line.endswith(b"\n") and line.count(b"\n") == 1
        back = p.decode_reply(line)
        assert type(back) is type(reply)
    data = p.decode_reply(p.encode(p.Ok(op="status", data=status))).data  # type: ignore[union-attr]
    assert msgspec.convert(data, Status) == status
    # A newer service may add fields: a client ignores them.
    data["cell"]["new_field"] = 1
    assert msgspec.convert(data, Status).cell.state == "idle"
    with pytest.raises(ProtocolError):
        p.decode_reply(b'{"reply":"maybe"}')


def _run_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_scenario_arguments(parser)
    return parser.parse_args(argv)


def _start_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_control_arguments(parser, "start")
    return parser.parse_args(argv)


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["--scenario", "lid"],
        ["--length", "40", "--thickness", "1.5", "--delta0", "auto", "--theta0", "30"],
        ["--eps1", "5", "--eps2", "4", "--mu-ab", "0.3", "--mu-a", "0.25", "--mu-g", "0.05"],
        ["--scenario", "battery", "--rho", "9", "--max-opening", "80", "--mu-b", "0.4"],
    ],
)
def test_start_overrides_give_the_scenario_sdi_run_gives(argv: list[str]) -> None:
    want = scenario_from_args(_run_args(argv))
    args = _start_args(argv)
    req = p.Start(scenario=args.scenario, overrides=overrides_from_args(args))
    # Through the wire and back, as the service sees it.
    req = p.decode_request(p.encode(req))
    assert isinstance(req, p.Start)
    assert scenario_for(req, "card") == want


def test_start_without_a_scenario_takes_the_services_own() -> None:
    args = _start_args(["--length", "40"])
    assert args.scenario is None
    req = p.Start(overrides=overrides_from_args(args))
    assert scenario_for(req, "lid").name == "lid"
    with pytest.raises(ConfigError, match="unknown scenario 'nope'"):
        scenario_for(p.Start(scenario="nope"), "card")
    with pytest.raises(ConfigError, match="length_mm"):
        scenario_for(p.Start(overrides=p.Overrides(length_mm=-1)), "card")
