"""One error hierarchy (docs/architecture.md): every error class in its package's errors
module, every timeout a ``TimeoutError``, every lost link a ``ConnectionError``, every error
the project raises on purpose an ``SdiError`` — checked on every class the package defines."""

from __future__ import annotations

import importlib
import pkgutil

import pytest

from sdi_hw.errors import SdiError

#: Exceptions used for control flow inside the URScript interpreter, not errors.
CONTROL_FLOW = {"Halt", "_Return", "_Break", "_Continue"}
#: The fakes' wire-level errors stay plain ``Exception``/``ValueError``: they never leave the
#: fake (each becomes the device's own reply on the wire: a Modbus exception, a runtime
#: exception message, a refused package).
FAKE_WIRE_ERRORS = {
    "sdi_hw.fakes.ur.errors",
    "sdi_hw.fakes.ur.urscript.errors",
    "sdi_hw.fakes.robotiq.errors",
}


def project_exceptions() -> list[type[BaseException]]:
    # The layers install under sdi_hw from folders of their own: walk each package's own path.
    for top in (
        "sdi_hw",
        *(f"sdi_hw.{p}" for p in ("drivers", "executive", "fakes", "calibration")),
    ):
        pkg = importlib.import_module(top)
        for info in pkgutil.walk_packages(pkg.__path__, f"{top}."):
            importlib.import_module(info.name)
    seen: list[type[BaseException]] = []
    todo: list[type[BaseException]] = [BaseException]
    while todo:
        cls = todo.pop()
        for sub in cls.__subclasses__():
            if sub not in seen:
                seen.append(sub)
                todo.append(sub)
    return [c for c in seen if c.__module__.startswith("sdi_hw.")]


EXCEPTIONS = project_exceptions()


def test_the_walk_finds_the_hierarchy() -> None:
    names = {c.__name__ for c in EXCEPTIONS}
    assert {
        "URError",
        "FTStaleData",
        "GuardNotTripped",
        "CameraStalled",
        "Refused",
        "ModbusException",
        "CompileError",
        "WorldUnstable",
        "SimCellError",
    } <= names


@pytest.mark.parametrize("cls", EXCEPTIONS, ids=lambda c: f"{c.__module__}.{c.__name__}")
def test_error_class_is_where_and_what_it_should_be(cls: type[BaseException]) -> None:
    if cls.__name__ in CONTROL_FLOW:
        return
    assert cls.__module__.endswith(".errors") or cls.__module__ == "sdi_hw.errors", (
        f"{cls.__name__} is defined in {cls.__module__}, not in its package's errors module"
    )
    name = cls.__name__
    if "Timeout" in name or "Stale" in name or "Stalled" in name:
        assert issubclass(cls, TimeoutError), f"{name} is a timeout but not a TimeoutError"
    if "LinkLost" in name or "LinkError" in name or name in ("NoService", "ServiceLost"):
        assert issubclass(cls, ConnectionError), f"{name} is a lost link, not a ConnectionError"
    if cls.__module__ not in FAKE_WIRE_ERRORS:
        assert issubclass(cls, SdiError), f"{name} is not an SdiError"


def test_one_name_per_event() -> None:
    names = [c.__name__ for c in EXCEPTIONS if c.__name__ not in CONTROL_FLOW]
    twice = sorted({n for n in names if names.count(n) > 1} - {"ProtocolError"})
    assert not twice, f"one event, several classes: {twice}"
