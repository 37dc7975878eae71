"""The README's "use the drivers from Python" example, run exactly as written against the fakes
its shell block starts (the pty links moved into a temporary folder)."""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## Use the drivers from Python"


def readme_blocks() -> tuple[list[list[str]], str]:
    """The ``sdi fake`` command lines and the Python snippet of the README's section."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index(SECTION) :]
    section = section[: section.index("\n## ", len(SECTION))]
    sh = re.search(r"```sh\n(.*?)```", section, re.S)
    py = re.search(r"```python\n(.*?)```", section, re.S)
    assert sh and py, "the README's example lost its sh or python block"
    commands = [line.split("#")[0].split() for line in sh.group(1).splitlines() if line.strip()]
    assert all(c[:2] == ["sdi", "fake"] for c in commands), commands
    return commands, py.group(1)


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_the_readme_example_runs_against_the_fakes(tmp_path: Path) -> None:
    commands, snippet = readme_blocks()
    busy = [p for p in (30001, 30002, 30003, 30004, 29999) if not _port_free(p)]
    assert not busy, f"the UR fake's standard ports are taken: {busy}"
    fakes = []
    try:
        for cmd in commands:
            args = [a.replace("/tmp/", f"{tmp_path}/") for a in cmd[1:]]
            p = subprocess.Popen(
                [sys.executable, "-m", "sdi_hw.cli.main", *args, "--json"],
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                stdin=subprocess.DEVNULL,
                text=True,
            )
            fakes.append(p)
            assert p.stdout is not None
            ready = p.stdout.readline()  # each fake prints its endpoints once it serves
            assert json.loads(ready), f"{cmd} printed {ready!r}"
        script = tmp_path / "example.py"
        script.write_text(snippet.replace("/tmp/", f"{tmp_path}/"))
        out = subprocess.run(
            [sys.executable, str(script)], capture_output=True, text=True, timeout=90
        )
        assert out.returncode == 0, out.stderr[-2000:]
        said = out.stdout
        assert re.search(r"^TCP pose \[.*?\] RUNNING NORMAL$", said, re.S | re.M), said
        assert re.search(r"^wrench FTSample\(", said, re.M), said
        assert re.search(r"^gripper MoveResult\(", said, re.M), said
    finally:
        for p in fakes:
            p.terminate()
        for p in fakes:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
