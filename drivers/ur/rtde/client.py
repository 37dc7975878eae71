"""Asyncio RTDE client: handshake, a receive path that never stops reading, input writes.

One ``RTDEClient`` owns one TCP connection to port 30004 at a time. ``connect()`` runs the full
handshake (protocol version, controller version, the output recipe at the requested frequency,
every input recipe, start). Reading is an ``asyncio.Protocol`` (``_Link``): every chunk the
socket delivers is cut into packages and decoded in ``data_received``, so the newest state,
the subscribers and the ``wait_for`` predicates are served without a task wake-up per package.
A supervising task watches the link: when it drops, goes silent or carries a malformed
package, a typed error is recorded and the client reconnects, repeating the whole handshake
(``IN_USE`` is retried: a just-closed connection may still hold the inputs). Missed controller
cycles are counted from ``timestamp``.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
import socket
import time
from collections.abc import AsyncIterator, Callable, Mapping, Sequence
from dataclasses import dataclass, field

from sdi_hw.drivers.ur.errors import (
    ControllerRefused,
    InputInUse,
    LinkLost,
    ProtocolError,
    URError,
    VariableNotFound,
    VersionMismatch,
)
from sdi_hw.drivers.ur.rtde import codec
from sdi_hw.drivers.ur.rtde.codec import PackageType, Recipe, Value
from sdi_hw.drivers.ur.rtde.variables import expected_type

log = logging.getLogger(__name__)

#: A reply to a handshake request: ur_rtde waits 2.5 s; a live controller answers in < 10 ms.
REPLY_TIMEOUT_S = 2.0
#: No data package for this long while started = the link is dead (ur_rtde gives up at 2.5 s;
#: 1 s is 125 cycles on CB3, far beyond scheduling noise, and short enough to act on).
SILENCE_TIMEOUT_S = 1.0
#: Pause between reconnection attempts (grows to RECONNECT_MAX_S).
RECONNECT_BASE_S = 0.05
RECONNECT_MAX_S = 1.0
#: IN_USE after a reconnect: our previous connection may still own the inputs for a few
#: hundred ms (spec §10), so retry the handshake this many times, RECONNECT_BASE_S apart.
IN_USE_RETRIES = 20


@dataclass(frozen=True, slots=True)
class RTDEState:
    """One output data package, decoded, with the local monotonic time it arrived."""

    values: Mapping[str, Value]
    received_at: float
    #: Controller cycles skipped just before this package (0 = none), from ``timestamp``.
    missed_cycles: int = 0

    def __getitem__(self, name: str) -> Value:
        return self.values[name]

    @property
    def timestamp(self) -> float:
        return float(self.values["timestamp"])  # type: ignore[arg-type]


@dataclass
class StreamStats:
    """Counters since ``connect()`` (across reconnects)."""

    packages: int = 0
    missed_cycles: int = 0
    gaps: int = 0
    connections: int = 0
    errors: list[URError] = field(default_factory=list)


class _Subscriber:
    """A bounded queue of states; when the consumer lags, the oldest are dropped."""

    def __init__(self, depth: int) -> None:
        self.items: collections.deque[RTDEState] = collections.deque(maxlen=depth)
        self.event = asyncio.Event()
        self.dropped = 0

    def push(self, state: RTDEState) -> None:
        if len(self.items) == self.items.maxlen:
            self.dropped += 1
        self.items.append(state)
        self.event.set()


class _Link(asyncio.Protocol):
    """One TCP connection: cuts packages in ``data_received`` and hands them to the client.

    A protocol object rather than a stream reader: no coroutine wake-up per read, which is
    most of the client's CPU at 500 Hz.
    """

    def __init__(self, client: RTDEClient) -> None:
        self.client = client
        self.framer = codec.Framer()
        self.transport: asyncio.Transport | None = None
        self.lost: asyncio.Future[URError] = asyncio.get_running_loop().create_future()
        self.last_rx = time.monotonic()

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def data_received(self, data: bytes) -> None:
        now = time.monotonic()
        self.last_rx = now
        try:
            for ptype, payload in self.framer.feed(data):
                self.client._on_package(self, ptype, payload, now)
        except ProtocolError as exc:
            self.fail(exc)

    def connection_lost(self, exc: Exception | None) -> None:
        why = f"RTDE connection failed: {exc}" if exc else "RTDE connection closed"
        self.fail(LinkLost(why))

    def fail(self, exc: URError) -> None:
        if not self.lost.done():
            self.lost.set_result(exc)
            self.client._link_failed(self, exc)
        if self.transport is not None and not self.transport.is_closing():
            self.transport.abort()


class RTDEClient:
    """RTDE connection with one output recipe and any number of named input recipes."""

    def __init__(
        self,
        host: str,
        port: int = 30004,
        *,
        outputs: Sequence[str],
        frequency_hz: float = 500.0,
        inputs: Mapping[str, Sequence[str]] | None = None,
        connect_timeout_s: float = 5.0,
        silence_timeout_s: float = SILENCE_TIMEOUT_S,
        reconnect: bool = True,
        protocol: int = codec.PROTOCOL_V2,
    ) -> None:
        if "timestamp" not in outputs:
            outputs = ["timestamp", *outputs]
        self.host, self.port = host, port
        self.output_names = tuple(outputs)
        self.requested_frequency_hz = frequency_hz
        self.input_names = {k: tuple(v) for k, v in (inputs or {}).items()}
        self.connect_timeout_s = connect_timeout_s
        self.silence_timeout_s = silence_timeout_s
        self.auto_reconnect = reconnect
        self.requested_protocol = protocol

        self.protocol = protocol
        self.controller_version: codec.ControllerVersion | None = None
        self.frequency_hz = frequency_hz
        self.output_recipe: Recipe | None = None
        self.input_recipes: dict[str, Recipe] = {}
        self.latest: RTDEState | None = None
        self.stats = StreamStats()
        self.text_messages: collections.deque[codec.TextMessage] = collections.deque(maxlen=100)
        #: Set while a handshaken connection is streaming; cleared when the link is lost.
        self.connected = asyncio.Event()
        #: Set when the link is lost (cleared on the next successful handshake).
        self.disconnected = asyncio.Event()
        #: Set after every successful handshake (clear it to wait for the next reconnect).
        self.handshaken = asyncio.Event()
        #: Called (synchronously, in the receive task) for every new state.
        self.listeners: list[Callable[[RTDEState], None]] = []

        self._link: _Link | None = None
        self._streaming = False
        self._task: asyncio.Task[None] | None = None
        self._subscribers: set[_Subscriber] = set()
        self._replies: dict[int, asyncio.Future[bytes]] = {}
        self._waiters: set[asyncio.Future[RTDEState]] = set()
        self._closing = False
        self._fatal: URError | None = None

    # --- lifecycle ------------------------------------------------------------------------

    async def connect(self) -> None:
        """Open the connection, run the handshake, start streaming and the receive task."""
        self._closing = False
        self._fatal = None
        await self._connect_once()
        self._task = asyncio.create_task(self._run(), name=f"rtde-rx {self.host}:{self.port}")

    async def close(self) -> None:
        """Stop the receive task and close the socket (no PAUSE: the controller drops it)."""
        self._closing = True
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        self._close_link()
        self.connected.clear()
        for waiter in self._waiters:
            if not waiter.done():
                waiter.set_exception(LinkLost("RTDE client closed"))
        for sub in self._subscribers:
            sub.event.set()

    async def __aenter__(self) -> RTDEClient:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def is_streaming(self) -> bool:
        return self.connected.is_set()

    @property
    def fatal_error(self) -> URError | None:
        """An error that stopped reconnection (``NOT_FOUND``, version), if any."""
        return self._fatal

    # --- handshake ------------------------------------------------------------------------

    async def _connect_once(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            async with asyncio.timeout(self.connect_timeout_s):
                transport, link = await loop.create_connection(
                    lambda: _Link(self), self.host, self.port
                )
        except (OSError, TimeoutError) as exc:
            raise LinkLost(f"RTDE connect to {self.host}:{self.port} failed: {exc}") from exc
        sock = transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._link = link
        self._streaming = False
        try:
            await self._handshake()
        except BaseException:
            self._close_link()
            raise
        self._streaming = True
        self.stats.connections += 1
        self.disconnected.clear()
        self.connected.set()
        self.handshaken.set()

    async def _handshake(self) -> None:
        # 1. protocol version (v2, falling back to v1 as URCL does)
        self.protocol = self.requested_protocol
        reply = await self._request(
            codec.encode_protocol_version_request(self.protocol),
            PackageType.REQUEST_PROTOCOL_VERSION,
        )
        if not codec.decode_accepted_reply(reply, "REQUEST_PROTOCOL_VERSION reply"):
            if self.protocol == codec.PROTOCOL_V1:
                raise VersionMismatch("controller refused RTDE protocol version 1")
            reply = await self._request(
                codec.encode_protocol_version_request(codec.PROTOCOL_V1),
                PackageType.REQUEST_PROTOCOL_VERSION,
            )
            if not codec.decode_accepted_reply(reply, "REQUEST_PROTOCOL_VERSION reply"):
                raise VersionMismatch("controller refused RTDE protocol versions 2 and 1")
            self.protocol = codec.PROTOCOL_V1
        # 2. controller version
        reply = await self._request(
            codec.encode_controller_version_request(), PackageType.GET_URCONTROL_VERSION
        )
        version = codec.decode_controller_version_reply(reply)
        if version.major < 3:
            raise VersionMismatch(f"controller version {version} has no RTDE (need 3.x or 5.x)")
        self.controller_version = version
        self.frequency_hz = min(self.requested_frequency_hz, version.max_frequency_hz)
        # 3. output recipe
        reply = await self._request(
            codec.encode_setup_outputs_request(self.output_names, self.frequency_hz, self.protocol),
            PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS,
        )
        setup = codec.decode_setup_outputs_reply(reply, self.protocol)
        self.output_recipe = self._check_setup(self.output_names, setup, "output")
        # 4. input recipes
        self.input_recipes = {}
        for key, names in self.input_names.items():
            reply = await self._request(
                codec.encode_setup_inputs_request(names), PackageType.CONTROL_PACKAGE_SETUP_INPUTS
            )
            setup = codec.decode_setup_inputs_reply(reply)
            self.input_recipes[key] = self._check_setup(names, setup, "input")
        # 5. start
        reply = await self._request(codec.encode_start_request(), PackageType.CONTROL_PACKAGE_START)
        if not codec.decode_accepted_reply(reply, "CONTROL_PACKAGE_START reply"):
            raise ControllerRefused("controller refused to start RTDE synchronisation")

    def _check_setup(self, names: Sequence[str], setup: codec.SetupReply, kind: str) -> Recipe:
        if len(setup.types) != len(names):
            raise ProtocolError(
                f"{kind} setup: {len(names)} names requested, {len(setup.types)} types answered"
            )
        missing = setup.missing(names, codec.NOT_FOUND)
        if missing:
            raise VariableNotFound(missing)
        in_use = setup.missing(names, codec.IN_USE)
        if in_use:
            raise InputInUse(in_use)
        for name, typ in zip(names, setup.types, strict=True):
            if typ not in codec.TYPE_FORMATS:
                raise ProtocolError(f"{kind} setup: unknown type {typ!r} for {name}")
            want = expected_type(name)
            if want is not None and want != typ:
                raise VersionMismatch(f"controller says {name} is {typ}, expected {want}")
        if kind == "input" and setup.recipe_id == 0:
            raise ControllerRefused(f"controller gave input recipe id 0 for {list(names)}")
        return Recipe(setup.recipe_id, tuple(names), setup.types)

    async def _request(self, package: bytes, reply_type: int) -> bytes:
        """Send one handshake request and wait for the reply of the same type."""
        link = self._link
        assert link is not None and link.transport is not None
        fut: asyncio.Future[bytes] = asyncio.get_running_loop().create_future()
        self._replies[reply_type] = fut
        link.transport.write(package)
        try:
            async with asyncio.timeout(REPLY_TIMEOUT_S):
                return await fut
        except TimeoutError:
            name = PackageType(reply_type).name
            raise LinkLost(f"no RTDE {name} reply within {REPLY_TIMEOUT_S} s") from None
        finally:
            self._replies.pop(reply_type, None)

    # --- receiving ------------------------------------------------------------------------

    def _on_package(self, link: _Link, ptype: int, payload: bytes, now: float) -> None:
        """Called by the link for every complete package (in ``data_received``)."""
        if link is not self._link:
            return
        if ptype == PackageType.DATA_PACKAGE:
            if self._streaming:
                self._on_data(payload, now)
        elif ptype == PackageType.TEXT_MESSAGE:
            self._on_text(payload)
        else:
            fut = self._replies.pop(ptype, None)
            if fut is not None and not fut.done():
                fut.set_result(payload)

    def _link_failed(self, link: _Link, exc: URError) -> None:
        """The link closed or carried nonsense: fail whatever waits on a reply."""
        if link is not self._link:
            return
        for fut in self._replies.values():
            if not fut.done():
                fut.set_exception(exc)
        self._replies.clear()

    async def _run(self) -> None:
        while not self._closing:
            link = self._link
            assert link is not None
            exc = await self._watch(link)
            self._lost(exc)
            if not self.auto_reconnect or self._closing:
                return
            await self._reconnect()
            if self._fatal is not None:
                return

    async def _watch(self, link: _Link) -> URError:
        """Wait until the link fails or goes silent for ``silence_timeout_s``."""
        tick = self.silence_timeout_s / 4
        while True:
            try:
                async with asyncio.timeout(tick):
                    return await asyncio.shield(link.lost)
            except TimeoutError:
                if time.monotonic() - link.last_rx > self.silence_timeout_s:
                    exc = LinkLost(f"no RTDE data for {self.silence_timeout_s} s")
                    link.fail(exc)
                    return exc

    def _on_data(self, payload: bytes, now: float) -> None:
        recipe = self.output_recipe
        assert recipe is not None
        values = codec.decode_data_package(payload, recipe, self.protocol == codec.PROTOCOL_V2)
        mapping = dict(zip(recipe.names, values, strict=True))
        missed = 0
        prev = self.latest
        if prev is not None and self.stats.packages:
            period = 1.0 / self.frequency_hz
            dt = float(mapping["timestamp"]) - prev.timestamp  # type: ignore[arg-type]
            missed = max(0, round(dt / period) - 1)
            if missed:
                self.stats.missed_cycles += missed
                self.stats.gaps += 1
        state = RTDEState(mapping, now, missed)
        self.latest = state
        self.stats.packages += 1
        for sub in self._subscribers:
            sub.push(state)
        for listener in tuple(self.listeners):
            try:
                listener(state)
            except Exception:  # a listener's bug must not take the link down
                log.exception("RTDE state listener %r failed", listener)

    def _on_text(self, payload: bytes) -> None:
        try:
            msg = codec.decode_text_message(payload, self.protocol)
        except ProtocolError:
            log.warning("undecodable RTDE text message %r", payload)
            return
        self.text_messages.append(msg)
        log.info("RTDE controller message [%s] %s: %s", msg.level, msg.source, msg.message)

    def _lost(self, exc: URError) -> None:
        log.warning("RTDE link to %s:%s lost: %s", self.host, self.port, exc)
        self.stats.errors.append(exc)
        self._streaming = False
        self.connected.clear()
        self.disconnected.set()
        self.latest = None
        for fut in self._replies.values():
            if not fut.done():
                fut.set_exception(LinkLost(str(exc)))
        self._replies.clear()
        for waiter in self._waiters:
            if not waiter.done():
                waiter.set_exception(LinkLost(str(exc)))
        for sub in self._subscribers:
            sub.event.set()

    async def _reconnect(self) -> None:
        self._close_link()
        delay = RECONNECT_BASE_S
        in_use = 0
        while not self._closing:
            try:
                await self._connect_once()
                return
            except InputInUse as exc:
                in_use += 1
                if in_use > IN_USE_RETRIES:
                    self._fatal = exc
                    self.stats.errors.append(exc)
                    return
                await asyncio.sleep(RECONNECT_BASE_S)
            except (VariableNotFound, VersionMismatch) as exc:
                self._fatal = exc
                self.stats.errors.append(exc)
                return
            except URError as exc:
                log.info("RTDE reconnect failed: %s", exc)
                await asyncio.sleep(delay)
                delay = min(delay * 2, RECONNECT_MAX_S)

    def _close_link(self) -> None:
        link, self._link = self._link, None
        if link is not None and link.transport is not None:
            link.transport.close()

    # --- requests while streaming -----------------------------------------------------------

    async def pause(self) -> None:
        """Send PAUSE and wait for the controller's accept."""
        payload = await self._live_request(
            codec.encode_pause_request(), PackageType.CONTROL_PACKAGE_PAUSE
        )
        if not codec.decode_accepted_reply(payload, "CONTROL_PACKAGE_PAUSE reply"):
            raise ControllerRefused("controller refused to pause RTDE synchronisation")

    async def start(self) -> None:
        """Send START again after a pause."""
        payload = await self._live_request(
            codec.encode_start_request(), PackageType.CONTROL_PACKAGE_START
        )
        if not codec.decode_accepted_reply(payload, "CONTROL_PACKAGE_START reply"):
            raise ControllerRefused("controller refused to start RTDE synchronisation")

    async def _live_request(self, package: bytes, reply_type: int) -> bytes:
        fut: asyncio.Future[bytes] = asyncio.get_running_loop().create_future()
        self._replies[reply_type] = fut
        self._write(package)
        try:
            async with asyncio.timeout(REPLY_TIMEOUT_S):
                return await fut
        except TimeoutError:
            name = PackageType(reply_type).name
            raise LinkLost(f"no {name} reply in {REPLY_TIMEOUT_S} s") from None
        finally:
            self._replies.pop(reply_type, None)

    def send_text(self, message: str, source: str = "sdi", level: int = 3) -> None:
        """Write a TEXT_MESSAGE to the controller log."""
        msg = codec.TextMessage(message, source, level)
        self._write(codec.encode_text_message(msg, self.protocol))

    def write_inputs(self, key: str, values: Sequence[Value]) -> None:
        """Send one input data package on the named recipe (no await: it goes out now)."""
        recipe = self.input_recipes.get(key)
        if recipe is None:
            if key in self.input_names:
                # Asked for, but not (yet again) set up: the handshake is being repeated.
                raise LinkLost(f"RTDE input recipe {key!r} is not set up yet (reconnecting)")
            raise KeyError(f"no input recipe {key!r}; have {sorted(self.input_names)}")
        self._write(codec.encode_data_package(recipe, values))

    def _write(self, package: bytes) -> None:
        link = self._link
        if (
            link is None
            or link.transport is None
            or not self.connected.is_set()
            or link.transport.is_closing()
        ):
            raise LinkLost(f"RTDE link to {self.host}:{self.port} is down")
        link.transport.write(package)

    # --- reading state --------------------------------------------------------------------

    def age_s(self) -> float:
        """Seconds since the newest state arrived (inf when there is none)."""
        if self.latest is None:
            return float("inf")
        return time.monotonic() - self.latest.received_at

    def is_fresh(self, cycles: float = 3.0) -> bool:
        """The newest state is at most ``cycles`` output periods old."""
        return self.age_s() <= cycles / self.frequency_hz

    async def states(self, depth: int = 64) -> AsyncIterator[RTDEState]:
        """Every new state from now on (oldest dropped if the consumer lags ``depth``).

        Ends with ``LinkLost`` when the link drops (iterate again after a reconnect).
        """
        sub = _Subscriber(depth)
        self._subscribers.add(sub)
        try:
            while True:
                while sub.items:
                    yield sub.items.popleft()
                if not self.connected.is_set() or self._closing:
                    raise LinkLost(f"RTDE link to {self.host}:{self.port} is down")
                sub.event.clear()
                await sub.event.wait()
        finally:
            self._subscribers.discard(sub)

    async def wait_for(self, predicate: Callable[[RTDEState], bool], timeout_s: float) -> RTDEState:
        """The first state (the current one included) for which ``predicate`` holds.

        The predicate runs in the receive task as each state is decoded (no task wake-up per
        state); an exception it raises is raised here. ``LinkLost`` if the link drops,
        ``TimeoutError`` after ``timeout_s``.
        """
        if self.latest is not None and predicate(self.latest):
            return self.latest
        if not self.connected.is_set() or self._closing:
            raise LinkLost(f"RTDE link to {self.host}:{self.port} is down")
        fut: asyncio.Future[RTDEState] = asyncio.get_running_loop().create_future()

        def listener(state: RTDEState) -> None:
            if fut.done():
                return
            try:
                if predicate(state):
                    fut.set_result(state)
            except Exception as exc:  # handed to the waiter, never to the receive task
                fut.set_exception(exc)

        self.listeners.append(listener)
        self._waiters.add(fut)
        try:
            async with asyncio.timeout(timeout_s):
                return await fut
        finally:
            self.listeners.remove(listener)
            self._waiters.discard(fut)
