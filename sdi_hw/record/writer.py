"""The MCAP run recorder: JSON messages with JSON schemas, written by a thread fed by a queue.

``write`` only timestamps and enqueues (no encoding, no I/O), so the event loop never blocks on
the file. The thread encodes with msgspec, writes 64 KiB zstd chunks, and also closes the open
chunk every ``FLUSH_PERIOD_S`` so a crash (power loss, ``kill -9``) loses less than a second:
``sdi_hw.record.reader`` recovers every completed chunk of a file that was never finished.

A write that fails (a full disk, an I/O error) ends the thread: ``failure`` says so from then
on (the executive's health watcher faults the run on it: a run goes on only while it is
recorded), later messages are dropped, and ``close`` raises it. What was written up to the
last finished chunk reads back.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path
from typing import Any

import msgspec
from mcap.writer import CompressionType, Writer

from sdi_hw.record.errors import RecordWriteFailed
from sdi_hw.record.schemas import CHANNELS, GENERIC

#: Chunk size: small enough that a chunk fills in about a second at the executive's rates.
CHUNK_SIZE = 64 * 1024
#: Close the open chunk at least this often, so a crash loses less than a second.
FLUSH_PERIOD_S = 0.5
#: How long ``close`` waits for the thread to drain the queue.
CLOSE_TIMEOUT_S = 10.0

_STOP = object()


def _enc_hook(obj: Any) -> Any:
    # numpy scalars and arrays (msgspec cannot encode numpy.float64 on its own)
    tolist = getattr(obj, "tolist", None)
    if tolist is not None:
        return tolist()
    raise NotImplementedError(f"cannot record a {type(obj).__name__}")


class RunRecorder:
    """One run's MCAP file. Use as a context manager, or call ``close`` when done."""

    def __init__(self, path: str | Path, *, metadata: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._q: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._encoder = msgspec.json.Encoder(enc_hook=_enc_hook)
        self._error: BaseException | None = None
        self._closed = False
        self.count = 0
        self._metadata = metadata or {}
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self._thread.start()

    def write(self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None) -> None:
        """Queue one message (never blocks; after ``close`` or a failure it is dropped)."""
        if self._closed or self._error is not None:
            return
        self._q.put((topic, payload, time.time_ns() if log_time_ns is None else log_time_ns))

    def close(self) -> None:
        """Drain the queue, finish the file (summary and index), and join the thread."""
        if self._closed:
            return
        self._closed = True
        self._q.put(_STOP)
        self._thread.join(CLOSE_TIMEOUT_S)
        failure = self.failure
        if failure is not None:
            raise failure from self._error

    @property
    def failure(self) -> RecordWriteFailed | None:
        """Why the record cannot be written on, once a write failed (else None)."""
        err = self._error
        if err is None:
            return None
        return RecordWriteFailed(f"the run record {self.path} cannot be written: {err}")

    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        try:
            with self.path.open("wb") as f:
                w = Writer(f, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
                w.start(profile="", library="sdi-hw")
                for k, v in self._metadata.items():
                    w.add_metadata(k, {"value": str(v)})
                channels: dict[str, int] = {}
                seq = 0
                last_flush = time.monotonic()
                while True:
                    try:
                        item = self._q.get(timeout=FLUSH_PERIOD_S)
                    except queue.Empty:
                        item = None
                    if item is _STOP:
                        break
                    if item is not None:
                        topic, payload, t_ns = item
                        cid = channels.get(topic)
                        if cid is None:
                            name, schema = CHANNELS.get(topic, GENERIC)
                            sid = w.register_schema(name, "jsonschema", msgspec.json.encode(schema))
                            cid = w.register_channel(topic, "json", sid)
                            channels[topic] = cid
                        w.add_message(cid, t_ns, self._encoder.encode(payload), t_ns, seq)
                        seq += 1
                        self.count += 1
                    now = time.monotonic()
                    if now - last_flush >= FLUSH_PERIOD_S:
                        w.flush()
                        last_flush = now
                w.finish()
        except BaseException as exc:  # reported by close()
            self._error = exc
