"""Test hygiene shared by every test: no task may outlive its test."""

from __future__ import annotations

import asyncio
import contextlib

import pytest


@pytest.fixture(autouse=True)
async def _no_lingering_tasks():
    """Fail a test that leaves asyncio tasks running (after aioesphomeapi and pymodbus)."""
    before = asyncio.all_tasks()
    yield
    await asyncio.sleep(0)
    current = asyncio.current_task()
    left = [t for t in asyncio.all_tasks() - before if t is not current and not t.done()]
    for task in left:
        task.cancel()
    if left:
        await asyncio.gather(*left, return_exceptions=True)
    assert not left, f"test left tasks running: {[t.get_coro() for t in left]}"


def pytest_addoption(parser: pytest.Parser) -> None:
    """``--cell`` where the installed plugin (``sdi_hw.pytest_cell_option``) is missing: an
    environment installed before it (reinstall: ``pip install -e .``)."""
    from sdi_hw.pytest_cell_option import HELP

    with contextlib.suppress(ValueError):  # the plugin registered it already
        parser.addoption("--cell", metavar="FILE", default=None, help=HELP)
