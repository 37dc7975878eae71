"""The service's errors: each names what went wrong and what the operator can do about it."""

from __future__ import annotations

from sdi_hw.errors import SdiError


class ServiceError(SdiError):
    """Root of the service layer's errors."""


class NoService(ServiceError, ConnectionError):
    """No service answers: no control socket where a client looks, or nobody listens on it,
    or the caller may not open it (the message says which, and where it looked)."""


class ServiceLost(ServiceError, ConnectionError):
    """The service closed the connection before the conversation was over (it stopped)."""


class ReplyTimeout(ServiceError, TimeoutError):
    """The service did not reply within the client's deadline."""


class CellHeld(ServiceError):
    """Another process holds the cell (a running ``sdi service`` or ``sdi run --config``)."""

    def __init__(self, message: str, *, pid: int | None = None) -> None:
        super().__init__(message)
        self.pid = pid


class SocketInUse(ServiceError):
    """Another service already listens on the control socket's path."""


class Refused(ServiceError):
    """The cell refuses a request now; the message says why and what to do first
    ("retry refused: a protective stop holds the arm; clear it on the pendant, then
    `sdi recover`")."""


class ProtocolError(ServiceError, ValueError):
    """A line is not a valid request or reply of the control protocol."""

    def __init__(
        self, code: str, reason: str, *, op: str | None = None, rid: int | str | None = None
    ) -> None:
        super().__init__(reason)
        self.code = code
        self.reason = reason
        #: The request's ``op`` and ``id`` when they could be read (the error reply echoes them).
        self.op = op
        self.rid = rid


class ErrorReply(ServiceError):
    """The service answered a request with an error (``code``: ``protocol.ERROR_CODES``)."""

    def __init__(self, code: str, reason: str) -> None:
        super().__init__(reason)
        self.code = code
        self.reason = reason
