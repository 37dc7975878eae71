"""The hardware-in-the-loop acceptance: ``sdi selftest``'s rows, one test each.

``pytest -m hil --cell cell.toml`` runs them against the real cell of that file (the selftest
moves the gripper and the arm, within the bounds it prints: the operator's yes is running the
command); without ``--cell`` they run against an ``sdi sim`` started once for the session, so
the suite runs in CI and cannot rot. The selftest runs once; each row is then its own test."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from doubles.sim_thread import sim_in_thread

from sdi_hw.calibration import motion
from sdi_hw.calibration.selftest import ROWS, Selftest, run_selftest
from sdi_hw.cli.selftest import table
from sdi_hw.config.cell import load_cell_config
from sdi_hw.output import progress

pytestmark = [pytest.mark.hil, pytest.mark.timeout(180)]
RUN_TIMEOUT_S = 120.0


async def _selftest(path: Path) -> Selftest:
    async with asyncio.timeout(RUN_TIMEOUT_S):
        return await run_selftest(load_cell_config(path), motion.always_yes, progress)


@pytest.fixture(scope="module")
def selftest(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Selftest:
    """The selftest, once for the module: on the cell file given (``--cell``), else on a
    simulated cell started for it and stopped as soon as it has run (a cell left running
    would take a third of a core from every later test)."""
    given = request.config.getoption("--cell")
    if given:
        result = asyncio.run(_selftest(Path(given)))
    else:
        with sim_in_thread(tmp_path_factory.mktemp("hil")) as sim:
            result = asyncio.run(_selftest(sim.config_path))
    print(table(result))  # shown with -s or -rA
    return result


@pytest.mark.parametrize("row", ROWS)
def test_row_passes(selftest: Selftest, row: str) -> None:
    found = [r for r in selftest.rows if r.name == row]
    assert found, f"no row {row!r}:\n{table(selftest)}"
    r = found[0]
    assert r.passed, f"{row}: {r.reading} (threshold: {r.threshold})"


def test_every_row_is_a_test(selftest: Selftest) -> None:
    assert [r.name for r in selftest.rows] == list(ROWS), table(selftest)
