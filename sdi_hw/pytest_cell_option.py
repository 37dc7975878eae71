"""The ``--cell FILE`` option of the ``hil`` test suite, as a pytest plugin (the ``pytest11``
entry point in pyproject.toml). A plugin's options are known before pytest reads its command
line, so ``pytest -m hil --cell /etc/sdi/cell.toml`` takes the path as the option's value; an
option of ``tests/conftest.py`` is not, and the path would be read as a test path."""

from __future__ import annotations

from typing import Any

HELP = (
    "the hil suite (-m hil) against the real cell of this cell file (it moves the gripper and "
    "the arm: docs/calibration.md); without it, against an `sdi sim` the suite starts"
)


def pytest_addoption(parser: Any) -> None:
    parser.addoption("--cell", metavar="FILE", default=None, help=HELP)
