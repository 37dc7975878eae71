"""State stream from the fake UR controller at 500 Hz: completeness, jitter and client CPU.

The fake runs in its own process (``sdi fake ur --ephemeral --json``). The client here is a
minimal raw-socket RTDE reader written for this benchmark (blocking socket, ``struct``), so
the figure measures the fake's stream and the cost of reading it, not any driver.

Figures: every package received (no gap in ``timestamp``), inter-arrival p99 ≤ 3 ms, client
CPU ≤ 5 % of one core (process CPU time over the run). Writes ``bench/results/ur_stream.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "ur_stream.json"
NAMES = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "actual_TCP_force",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "output_int_register_24",
]
#: How long to wait for the fake to print its ports (it imports numpy, scipy, lark).
START_TIMEOUT_S = 30.0
FREQ_HZ = 500.0


def _recv_exact(sock: socket.socket, n: int, buf: bytearray) -> None:
    while len(buf) < n:
        chunk = sock.recv(65536)
        if not chunk:
            raise ConnectionError("the fake closed the RTDE connection")
        buf += chunk


def _request(sock: socket.socket, buf: bytearray, ptype: str, payload: bytes = b"") -> bytes:
    sock.sendall(struct.pack(">HB", 3 + len(payload), ord(ptype)) + payload)
    while True:
        _recv_exact(sock, 3, buf)
        size, t = struct.unpack_from(">HB", buf)
        _recv_exact(sock, size, buf)
        body = bytes(buf[3:size])
        del buf[:size]
        if t == ord(ptype):
            return body


def measure(seconds: float, prefix: list[str]) -> tuple[dict, str]:
    """Start the fake (command ``prefix`` + the CLI), stream for ``seconds``; (figures, version)."""
    proc = subprocess.Popen(
        [*prefix, sys.executable, "-m", "sdi_hw.cli.main", "fake", "ur", "--ephemeral", "--json"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        t_start = time.monotonic()
        line = proc.stdout.readline()
        if not line or time.monotonic() - t_start > START_TIMEOUT_S:
            raise RuntimeError("the fake did not print its ports")
        port = json.loads(line)["rtde"]
        sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        buf = bytearray()
        assert _request(sock, buf, "V", struct.pack(">H", 2)) == b"\x01"
        ver = struct.unpack(">IIII", _request(sock, buf, "v"))
        reply = _request(sock, buf, "O", struct.pack(">d", FREQ_HZ) + ",".join(NAMES).encode())
        types = reply[1:].decode().split(",")
        assert "NOT_FOUND" not in types, types
        fmt = {"DOUBLE": "d", "VECTOR6D": "6d", "INT32": "i", "UINT32": "I"}
        st = struct.Struct(">B" + "".join(fmt[t] for t in types))
        assert _request(sock, buf, "S") == b"\x01"
        arrivals: list[float] = []
        stamps: list[float] = []
        cpu0 = time.process_time()
        t0 = time.monotonic()
        end = t0 + seconds
        u = ord("U")
        while True:
            chunk = sock.recv(65536)
            now = time.monotonic()
            if not chunk:
                raise ConnectionError("stream ended early")
            buf += chunk
            while len(buf) >= 3:
                size, t = struct.unpack_from(">HB", buf)
                if len(buf) < size:
                    break
                if t == u:
                    stamps.append(st.unpack_from(buf, 3)[1])
                    arrivals.append(now)
                del buf[:size]
            if now >= end:
                break
        cpu = time.process_time() - cpu0
        wall = time.monotonic() - t0
        sock.close()
    finally:
        proc.terminate()
        _, fake_err = proc.communicate(timeout=10)
    gaps_ms = np.diff(arrivals) * 1e3
    steps = np.round(np.diff(np.array(stamps)) / (1.0 / FREQ_HZ)).astype(int)
    missed = int(np.sum(steps - 1))
    p99 = float(np.percentile(gaps_ms, 99))
    cpu_pct = 100.0 * cpu / wall
    figures = {
        "packages_received": len(stamps),
        "packages_expected_from_timestamps": int(steps.sum()) + 1,
        "missed_cycles": missed,
        "inter_arrival_ms": {
            "mean": float(gaps_ms.mean()),
            "p50": float(np.percentile(gaps_ms, 50)),
            "p99": p99,
            "max": float(gaps_ms.max()),
        },
        "client_cpu_percent_of_one_core": cpu_pct,
        "duration_s": wall,
        "fake_says": fake_err.strip().splitlines()[-1] if fake_err.strip() else "",
        "goals": {
            "every_package_received": {"goal": "missed_cycles == 0", "pass": missed == 0},
            "inter_arrival_p99_ms": {"goal": "<= 3.0", "value": p99, "pass": p99 <= 3.0},
            "client_cpu_percent": {"goal": "<= 5.0", "value": cpu_pct, "pass": cpu_pct <= 5.0},
        },
    }
    return figures, ".".join(map(str, ver))


#: Scheduling in each run, side by side: the fake as any process; the fake with the real-time
#: priority a real controller's control thread has (SCHED_FIFO 10 via chrt, needs root); and
#: the client at real-time priority too (ur_rtde's ``rt_priority`` option does the same), which
#: shows how much of the jitter is the shared machine's scheduling rather than the fake.
VARIANTS = {
    "normal_priority": ([], False),
    "fake_realtime_priority": (["chrt", "-f", "10"], False),
    "fake_and_client_realtime_priority": (["chrt", "-f", "10"], True),
}


def _set_self_realtime(on: bool) -> bool:
    """Run this (client) process at SCHED_FIFO 5, or back at SCHED_OTHER; False if refused."""
    try:
        if on:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(5))
        else:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        return False
    return True


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    runs: dict[str, dict] = {}
    version = ""
    for name, (prefix, client_rt) in VARIANTS.items():
        if prefix and shutil.which(prefix[0]) is None:
            continue
        if client_rt and not _set_self_realtime(True):
            continue
        try:
            runs[name], version = measure(args.seconds, prefix)
        except (OSError, RuntimeError) as exc:
            runs[name] = {"error": str(exc)}
        finally:
            if client_rt:
                _set_self_realtime(False)
    result = {
        "benchmark": "ur_stream",
        "what": "RTDE output stream at 500 Hz from the fake (own process) to a raw-socket reader",
        "controller_version": version,
        "recipe": NAMES,
        "seconds_per_run": args.seconds,
        "runs": runs,
        "headline": "normal_priority",
        "machine": {
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "python": platform.python_version(),
            "load_average_at_end": os.getloadavg(),
            "note": "2 shared cores; other work (tests, other helpers) may have been running",
        },
    }
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    RESULT.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["runs"], indent=2))
    head = runs.get("normal_priority", {})
    return 0 if head.get("goals") and all(g["pass"] for g in head["goals"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
