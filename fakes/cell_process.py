"""The simulated cell as a supervised child process: ``SimChild`` starts it, reads its
endpoints, and stops it again whatever happens (shared by ``sdi run``, ``sdi trials`` and the
tests); ``python -m sdi_hw.fakes.cell_process ARGS`` is the child itself (``sdi sim``'s
arguments, ``sdi_hw.fakes.cell_cli``).

The child runs in its own session, so a Ctrl-C at the terminal reaches only the parent, which
stops the arm first and the cell after; ``PR_SET_PDEATHSIG`` sends it SIGTERM if the parent
dies without stopping it. Its first stdout line (``--json``) gives the endpoints and the
camera's view poses, the file ``--config-out`` the drivers' cell configuration; its last line,
after SIGTERM, the world's ground truth and the controller's events.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sdi_hw.children import die_with_parent
from sdi_hw.errors import SdiError
from sdi_hw.fakes.errors import SimCellError

#: The child cell's first line (its endpoints) may take this long: it imports MuJoCo, builds
#: the world and opens five servers and two ptys on a shared 2-core machine (~3 s idle).
SIM_START_TIMEOUT_S = 60.0
#: SIGTERM → exit of the child cell (it stops every fake and the world's thread, ~0.5 s);
#: after this it is killed.
SIM_STOP_TIMEOUT_S = 10.0
#: What the child runs: this module (its ``main``).
CHILD_MODULE = "sdi_hw.fakes.cell_process"


class SimChild:
    """``sdi sim --json --config-out`` in a child process: start, read where it is, stop.

    In its own session and with ``PR_SET_PDEATHSIG`` (see the module's docstring); ``stop``
    is idempotent, and ``async with`` stops it however the block ends."""

    def __init__(
        self,
        scenario: str,
        *,
        faults: str | None = None,
        workdir: str | Path | None = None,
        log_path: str | Path | None = None,
        extra_args: list[str] | None = None,
    ) -> None:
        self.scenario = scenario
        self.faults = faults
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if workdir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="sdi-run-")
            workdir = self._tmp.name
        self.config_path = Path(workdir) / "cell.toml"
        self.log_path = Path(log_path) if log_path else Path(workdir) / "sim.log"
        self.extra_args = list(extra_args or [])
        self.proc: asyncio.subprocess.Process | None = None
        self.endpoints: dict[str, Any] = {}
        #: The child's last line (world outcome, controller events), after ``stop``.
        self.final: dict[str, Any] | None = None

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    async def start(self) -> dict[str, Any]:
        cmd = [sys.executable, "-m", CHILD_MODULE, "--scenario", self.scenario]
        cmd += ["--json", "--config-out", str(self.config_path), *self.extra_args]
        if self.faults:
            cmd += ["--faults", str(self.faults)]
        log = await asyncio.to_thread(open, self.log_path, "wb")
        try:
            self.proc = await asyncio.create_subprocess_exec(
                *cmd,
                stdin=asyncio.subprocess.DEVNULL,
                stdout=asyncio.subprocess.PIPE,
                stderr=log,
                start_new_session=True,
                preexec_fn=die_with_parent,
            )
        finally:
            log.close()
        assert self.proc.stdout is not None
        try:
            async with asyncio.timeout(SIM_START_TIMEOUT_S):
                line = await self.proc.stdout.readline()
        except TimeoutError:
            tail = self._log_tail()
            await self.stop()
            raise SimCellError(
                f"the simulated cell printed no endpoints within {SIM_START_TIMEOUT_S:.0f} s: "
                f"{tail}"
            ) from None
        if not line:
            await self.proc.wait()
            tail = self._log_tail()
            await self.stop()
            raise SimCellError(
                f"the simulated cell exited at start (code {self.proc.returncode}): {tail}"
            )
        try:
            self.endpoints = json.loads(line)
        except json.JSONDecodeError:
            await self.stop()
            raise SimCellError(f"the simulated cell printed {line[:200]!r}, not JSON") from None
        return self.endpoints

    def _log_tail(self, n: int = 600) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-n:].strip() or "(empty log)"
        except OSError:
            return "(no log)"

    async def stop(self) -> dict[str, Any] | None:
        """SIGTERM, wait, read its last line; kill it if it does not go (idempotent)."""
        p = self.proc
        if p is None:
            return self.final
        if p.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGTERM)
        rest = b""
        try:
            async with asyncio.timeout(SIM_STOP_TIMEOUT_S):
                if p.stdout is not None:
                    rest = await p.stdout.read()
                await p.wait()
        except TimeoutError:
            with contextlib.suppress(ProcessLookupError):
                p.kill()
            await p.wait()
        for raw in reversed(rest.splitlines()):
            with contextlib.suppress(json.JSONDecodeError):
                obj = json.loads(raw)
                if isinstance(obj, dict) and obj.get("stopped"):
                    self.final = obj
                    break
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
        return self.final

    async def __aenter__(self) -> SimChild:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()


def main(argv: Sequence[str] | None = None) -> int:
    """The child: ``sdi sim`` with these arguments (errors as ``sdi sim: error: ...``, exit 1)."""
    import argparse

    from sdi_hw.fakes import cell_cli  # MuJoCo and the fakes: only in the child

    parser = argparse.ArgumentParser(prog="sdi sim", description=cell_cli.HELP)
    cell_cli.add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return cell_cli.run(args)
    except SdiError as exc:
        print(f"sdi sim: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("sdi sim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
