"""One holder per cell file, across processes: the second is refused with the holder's pid,
whatever path names the file and in whichever lock folder the holder took it; the lock goes
with the holder's process."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

from sdi_hw.service.errors import CellHeld, ServiceError
from sdi_hw.service.lock import CellLock, hold_cell, lock_name

pytestmark = pytest.mark.timeout(30)

HOLDER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from sdi_hw.service.lock import hold_cell
    with hold_cell(sys.argv[1], [Path(sys.argv[2])]) as lock:
        print(lock.path, flush=True)
        sys.stdin.read()  # until the test closes our stdin
    """
)


@pytest.fixture
def cell(tmp_path: Path) -> Path:
    path = tmp_path / "cell.toml"
    path.write_text("")
    return path


@pytest.fixture
def holder(cell: Path, tmp_path: Path) -> Iterator[subprocess.Popen[str]]:
    """Another process holding ``cell``'s lock in ``tmp_path / "held"``."""
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(cell), str(tmp_path / "held")],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip().endswith(".lock")  # it holds the lock now
    yield proc
    assert proc.stdin is not None
    if not proc.stdin.closed:
        proc.stdin.close()  # it lets go and exits
    proc.wait(10)
    proc.stdout.close()


def release(proc: subprocess.Popen[str]) -> None:
    assert proc.stdin is not None
    proc.stdin.close()
    assert proc.wait(10) == 0


def test_a_second_process_is_refused_with_the_holders_pid(
    cell: Path, tmp_path: Path, holder: subprocess.Popen[str]
) -> None:
    with pytest.raises(CellHeld) as exc:
        CellLock(cell, [tmp_path / "held"]).acquire()
    assert exc.value.pid == holder.pid
    assert f"the cell {cell} is held by pid {holder.pid}" in str(exc.value)
    assert "stop that one first" in str(exc.value)
    release(holder)
    with hold_cell(cell, [tmp_path / "held"]) as lock:  # the lock went with the process
        assert lock.path is not None
        assert lock.path.read_text() == f"{os.getpid()}\n{cell}\n"


def test_another_path_to_the_same_file_is_the_same_cell(
    cell: Path, tmp_path: Path, holder: subprocess.Popen[str]
) -> None:
    alias = tmp_path / "alias.toml"
    alias.symlink_to(cell)
    assert lock_name(alias) == lock_name(cell) != lock_name(tmp_path / "other.toml")
    with pytest.raises(CellHeld, match=f"pid {holder.pid}"):
        CellLock(alias, [tmp_path / "held"]).acquire()
    with hold_cell(tmp_path / "other.toml", [tmp_path / "held"]):  # another cell: free
        pass


def test_a_holder_in_another_lock_folder_is_seen_too(
    cell: Path, tmp_path: Path, holder: subprocess.Popen[str]
) -> None:
    # This process would take its lock in "mine" (first); the holder's is in "held".
    with pytest.raises(CellHeld, match=f"pid {holder.pid}"):
        CellLock(cell, [tmp_path / "mine", tmp_path / "held"]).acquire()
    assert not (tmp_path / "mine" / lock_name(cell)).exists()


def test_the_lock_is_taken_in_the_first_folder_this_user_may_write(
    cell: Path, tmp_path: Path
) -> None:
    blocked = tmp_path / "not-a-folder"
    blocked.write_text("")  # mkdir under it fails for root too
    with hold_cell(cell, [blocked / "sub", tmp_path / "second"]) as lock:
        assert lock.path == tmp_path / "second" / lock_name(cell)
        with pytest.raises(ServiceError, match="already held by this process"):
            lock.acquire()
    with pytest.raises(ServiceError, match="cannot create a lock file"):
        CellLock(cell, [blocked / "sub"]).acquire()
