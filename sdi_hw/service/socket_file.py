"""The control socket's file: bound with no moment of looser permissions, given to a group,
cleared when stale, removed only while it is still the one this process made.

The socket is bound under a umask that leaves only the owner's bits, then given its group and
its mode (at most 0660: owner and group read/write, nobody else) before ``listen``, so nobody
outside the group can connect even for an instant. A leftover socket of a dead service is
removed; one that still answers belongs to a running service and is left alone
(``SocketInUse``, naming that service's pid when it says).
"""

from __future__ import annotations

import contextlib
import grp
import json
import os
import socket
import stat
from pathlib import Path

from sdi_hw.service.errors import ServiceError, SocketInUse

#: Connections waiting to be accepted.
BACKLOG = 32
#: How long to wait for a service that may already listen on the path (s).
PROBE_TIMEOUT_S = 1.0


def group_id(group: str | int) -> int:
    """A group by name or number; ``ServiceError`` saying how to create a missing one."""
    if isinstance(group, int) or group.isdigit():
        return int(group)
    try:
        return grp.getgrnam(group).gr_gid
    except KeyError:
        raise ServiceError(
            f"no group {group!r} on this machine: create it (`sudo groupadd {group}`) and add the "
            "operators to it, or pass another --group"
        ) from None


def _probe(path: Path) -> str | None:
    """If a service answers at ``path``: a description of it (its pid if it says); None if
    nothing listens (a stale socket)."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC) as s:
        s.settimeout(PROBE_TIMEOUT_S)
        try:
            s.connect(str(path))
        except (ConnectionRefusedError, FileNotFoundError):
            return None
        except OSError as exc:
            return f"something (connecting gave: {exc.strerror})"
        try:
            s.sendall(b'{"op":"status"}\n')
            reply = json.loads(s.makefile("rb").readline())
            return f"a service with pid {reply['data']['service']['pid']}"
        except (OSError, ValueError, KeyError, TypeError):
            return "a process that does not speak the protocol"


def _clear_stale(path: Path) -> None:
    try:
        st = path.lstat()
    except FileNotFoundError:
        return
    if not stat.S_ISSOCK(st.st_mode):
        raise ServiceError(f"{path} exists and is not a socket: remove it or pass another --socket")
    holder = _probe(path)
    if holder is not None:
        raise SocketInUse(
            f"{holder} already listens at {path}: stop it first (`sdi status --socket {path}` "
            "shows what it runs), or pass another --socket"
        )
    path.unlink()


def bind_control_socket(
    path: Path, group: str | int | None = None, mode: int = 0o660
) -> tuple[socket.socket, int]:
    """A listening, non-blocking Unix stream socket at ``path``, and the file's inode."""
    if mode & ~0o660:
        raise ServiceError(
            f"socket mode {mode:04o} gives others than the owner and the group access; "
            "use 0660 or stricter"
        )
    gid = None if group is None else group_id(group)
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o755)
    _clear_stale(path)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
    old = os.umask(0o177)
    try:
        sock.bind(str(path))
    except OSError as exc:
        sock.close()
        raise ServiceError(f"cannot create the control socket {path}: {exc.strerror}") from None
    finally:
        os.umask(old)
    try:
        if gid is not None:
            try:
                os.chown(path, -1, gid)
            except PermissionError:
                raise ServiceError(
                    f"cannot give {path} to group {group}: this user is not a member of it"
                ) from None
        os.chmod(path, mode)
        inode = path.stat().st_ino
        sock.listen(BACKLOG)
        sock.setblocking(False)
    except BaseException:
        sock.close()
        with contextlib.suppress(OSError):
            path.unlink()
        raise
    return sock, inode


def remove_socket(path: Path, inode: int | None) -> None:
    """Remove the socket file if it is still the one bound (not a successor's)."""
    if inode is None:
        return
    with contextlib.suppress(OSError):
        if path.lstat().st_ino == inode:
            path.unlink()
