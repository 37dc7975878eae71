"""A small threaded HTTP server sending JPEG frames as ``multipart/x-mixed-replace``.

The same wire format as an IP camera's MJPEG stream (and what ``cv2.VideoCapture`` opens
through FFmpeg): one HTTP response whose body is an endless run of parts, each
``--frame\\r\\nContent-Type: image/jpeg\\r\\nContent-Length: N\\r\\n\\r\\n<jpeg>\\r\\n``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

BOUNDARY = "frame"
STREAM_PATH = "/stream.mjpg"
SNAPSHOT_PATH = "/snapshot.jpg"
FAULTS_PATH = "/faults"
#: How often a silent stream handler wakes to check for shutdown or a drop (s).
HANDLER_POLL_S = 0.25
#: How often the accept loop checks for shutdown (s): stop() returns within this.
SERVE_POLL_S = 0.05


@dataclass(frozen=True)
class EncodedFrame:
    """One published JPEG with its sequence number and render time (time.monotonic())."""

    seq: int
    jpeg: bytes
    rendered_at: float


class FrameBoard:
    """The newest encoded frame, handed from the render thread to every stream handler."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._frame: EncodedFrame | None = None
        self._closed = False

    def publish(self, frame: EncodedFrame) -> None:
        with self._cond:
            self._frame = frame
            self._cond.notify_all()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        with self._cond:
            return self._closed

    def newest(self) -> EncodedFrame | None:
        with self._cond:
            return self._frame

    def wait_newer(self, seq: int, timeout: float) -> EncodedFrame | None:
        """The newest frame if its seq is above ``seq``, waiting up to ``timeout`` for one."""
        with self._cond:
            self._cond.wait_for(
                lambda: self._closed or (self._frame is not None and self._frame.seq > seq),
                timeout,
            )
            if self._frame is not None and self._frame.seq > seq:
                return self._frame
            return None


class MjpegServer:
    """Serves a :class:`FrameBoard` on 127.0.0.1: ``/stream.mjpg`` and ``/snapshot.jpg``."""

    def __init__(
        self,
        board: FrameBoard,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        may_send: Callable[[], bool] = lambda: True,
        drop_generation: Callable[[], int] = lambda: 0,
        faults: Callable[[str], bytes] | None = None,
    ) -> None:
        self.board = board
        self._faults = faults
        self._may_send = may_send
        self._drop_generation = drop_generation
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.0"

            def do_GET(self) -> None:
                path = self.path.split("?", 1)[0]
                if path == STREAM_PATH:
                    server._stream(self)
                elif path == SNAPSHOT_PATH:
                    server._snapshot(self)
                elif path == FAULTS_PATH and server._faults is not None:
                    server._fault_control(self)
                else:
                    self.send_error(404, "try /stream.mjpg, /snapshot.jpg or /faults")

            def log_message(self, format: str, *args: object) -> None:
                pass

        self._httpd = ThreadingHTTPServer((host, port), Handler)
        self._httpd.daemon_threads = True
        self._thread: threading.Thread | None = None
        self.clients = 0
        self._clients_lock = threading.Lock()

    @property
    def port(self) -> int:
        return int(self._httpd.server_address[1])

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}{STREAM_PATH}"

    def start(self) -> None:
        self._thread = threading.Thread(
            target=self._httpd.serve_forever,
            args=(SERVE_POLL_S,),
            name="webcam-http",
            daemon=True,
        )
        self._thread.start()

    def stop(self) -> None:
        self.board.close()
        self._httpd.shutdown()
        self._httpd.server_close()
        if self._thread is not None:
            self._thread.join()

    # --- handlers (one thread per connection) ---------------------------------------------
    def _stream(self, h: BaseHTTPRequestHandler) -> None:
        h.send_response(200)
        h.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        h.send_header("Cache-Control", "no-cache")
        h.send_header("Connection", "close")
        h.end_headers()
        generation = self._drop_generation()
        newest = self.board.newest()
        seq = newest.seq if newest is not None else -1  # a new stream starts with a new frame
        with self._clients_lock:
            self.clients += 1
        try:
            while not self.board.closed and self._drop_generation() == generation:
                frame = self.board.wait_newer(seq, HANDLER_POLL_S)
                if frame is None or not self._may_send():
                    continue
                seq = frame.seq
                head = (
                    f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                    f"Content-Length: {len(frame.jpeg)}\r\n\r\n"
                ).encode()
                h.wfile.write(head + frame.jpeg + b"\r\n")
                h.wfile.flush()
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client went away
        finally:
            with self._clients_lock:
                self.clients -= 1

    def _fault_control(self, h: BaseHTTPRequestHandler) -> None:
        """``GET /faults?stall=1`` etc.: set fault hooks from outside the process; JSON reply."""
        assert self._faults is not None
        query = h.path.split("?", 1)[1] if "?" in h.path else ""
        try:
            body = self._faults(query)
        except ValueError as exc:
            h.send_error(400, str(exc))
            return
        h.send_response(200)
        h.send_header("Content-Type", "application/json")
        h.send_header("Content-Length", str(len(body)))
        h.end_headers()
        h.wfile.write(body)

    @property
    def watched(self) -> bool:
        """Somebody streams or waits for a snapshot (the render loop renders only then)."""
        with self._clients_lock:
            return self.clients > 0

    def _snapshot(self, h: BaseHTTPRequestHandler) -> None:
        frame = None
        if self._may_send():
            newest = self.board.newest()
            with self._clients_lock:
                self.clients += 1
            try:  # a fresh frame: the newest may be from before an idle spell
                frame = self.board.wait_newer(newest.seq if newest else -1, 2.0)
            finally:
                with self._clients_lock:
                    self.clients -= 1
        if frame is None:
            h.send_error(503, "no frame")
            return
        h.send_response(200)
        h.send_header("Content-Type", "image/jpeg")
        h.send_header("Content-Length", str(len(frame.jpeg)))
        h.end_headers()
        h.wfile.write(frame.jpeg)
