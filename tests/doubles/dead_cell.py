"""A cell file whose every device is missing: the arm's ports on a port nobody listens on, the
serial devices at paths that do not exist, the camera's stream unanswered; short timeouts, so
each device is found down quickly (the selftest's and the service's "all down" tests)."""

from __future__ import annotations

import socket
from pathlib import Path


def dead_cell_file(tmp_path: Path) -> Path:
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cell = tmp_path / "cell.toml"
    cell.write_text(
        f'[ur]\nhost = "127.0.0.1"\nrtde_port = {port}\nsecondary_port = {port}\n'
        f"dashboard_port = {port}\nconnect_timeout_s = 0.5\n"
        f'[gripper]\nport = "{tmp_path}/no-2f"\n[ft300]\nport = "{tmp_path}/no-ft300"\n'
        f'[camera]\nsource = "http://127.0.0.1:{port}/stream"\nopen_timeout_s = 1.0\n'
        "stall_timeout_s = 1.0\n"
    )
    return cell
