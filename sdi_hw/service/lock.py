"""One holder per cell: an exclusive ``flock`` on a file named after the cell file's real path.

``sdi service`` holds it for its whole life, ``sdi run --config`` for its one run, so the
second of them on the same cell file is refused with the holder's pid rather than both
driving one arm. The lock lives in the runtime directory (``paths.lock_dirs``) and goes with
the process: the kernel drops it when the holder exits, however it exits, so a stale file
never blocks anyone. The file holds the holder's pid and the cell file's path, for messages.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

from sdi_hw.service.errors import CellHeld, ServiceError
from sdi_hw.service.paths import lock_dirs


def lock_name(cell_file: str | os.PathLike[str]) -> str:
    """``cell-<16 hex digits>.lock``: the same for every path that names the same file."""
    real = os.path.realpath(cell_file)
    return f"cell-{hashlib.sha256(real.encode()).hexdigest()[:16]}.lock"


def _holder(fd: int) -> int | None:
    """The pid written in a lock file (None when unreadable or not yet written)."""
    try:
        text = os.pread(fd, 256, 0).decode(errors="replace")
        return int(text.split()[0])
    except (OSError, ValueError, IndexError):
        return None


class CellLock:
    """The lock on one cell file; ``acquire`` raises ``CellHeld`` naming the holder's pid."""

    def __init__(
        self, cell_file: str | os.PathLike[str], dirs: Sequence[Path] | None = None
    ) -> None:
        self.cell_file = Path(os.path.realpath(cell_file))
        self.dirs = list(dirs) if dirs is not None else lock_dirs()
        self.name = lock_name(cell_file)
        self.path: Path | None = None
        self._fd: int | None = None

    def _refuse(self, path: Path, fd: int) -> CellHeld:
        pid = _holder(fd)
        who = f"pid {pid}" if pid is not None else "another process (pid not yet written)"
        return CellHeld(
            f"the cell {self.cell_file} is held by {who} (lock {path}): a running "
            "`sdi service` or `sdi run --config` drives it; stop that one first "
            "(`systemctl stop sdi-hw` for the installed service)",
            pid=pid,
        )

    def _check_free(self) -> None:
        """Refuse if a process holds this cell's lock in any of the folders."""
        for folder in self.dirs:
            path = folder / self.name
            try:
                fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
            except OSError:
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                raise self._refuse(path, fd) from None
            finally:
                os.close(fd)

    def acquire(self) -> Path:
        """Take the lock (in the first folder this user may write); return the lock file."""
        if self._fd is not None:
            raise ServiceError(f"the lock on {self.cell_file} is already held by this process")
        self._check_free()
        tried = []
        for folder in self.dirs:
            path = folder / self.name
            try:
                folder.mkdir(parents=True, exist_ok=True, mode=0o755)
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                tried.append(f"{path}: {exc.strerror}")
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                err = self._refuse(path, fd)
                os.close(fd)
                raise err from None
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n{self.cell_file}\n".encode(), 0)
            self._fd, self.path = fd, path
            return path
        raise ServiceError(f"cannot create a lock file for {self.cell_file}: {'; '.join(tried)}")

    def release(self) -> None:
        """Drop the lock (idempotent). The file stays: removing it would race a newcomer
        that has it open already; an unlocked file blocks nobody."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(self._fd, 0)
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> CellLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


@contextlib.contextmanager
def hold_cell(
    cell_file: str | os.PathLike[str], dirs: Sequence[Path] | None = None
) -> Iterator[CellLock]:
    """``with hold_cell(cfg_path):`` the cell is this process's until the block ends."""
    with CellLock(cell_file, dirs) as lock:
        yield lock
