"""Primary (30001), secondary (30002) and real-time (30003) listeners.

All three accept URScript. Primary and secondary send the VERSION robot message first, then
ROBOT_STATE at 10 Hz and the robot messages the controller broadcasts (program started/stopped,
compile and runtime errors, ``textmsg``). Real-time sends nothing (it is deprecated for data
and clients such as ur_rtde never read it).
"""

from __future__ import annotations

import asyncio
import contextlib
import re
import time

from sdi_hw.fakes.ur.listener import TcpListener
from sdi_hw.fakes.ur.ports import MessageSource, ScriptSink

#: ROBOT_STATE period on primary/secondary (10 Hz, spec §3.2).
STATE_PERIOD_S = 0.1
#: Script text buffered per connection before the fake gives up on a block that never ends.
MAX_SCRIPT_BYTES = 4 << 20

#: What ``corrupt_next`` sends: a message size of 2, smaller than the 5-byte header.
CORRUPT = b"\x00\x00\x00\x02\x14"

_OPEN = re.compile(r"^\s*(def|sec|thread|if|while)\b.*:\s*(#.*)?$")
_END = re.compile(r"^\s*end\s*(#.*)?$")


class ScriptSplitter:
    """Cuts a text stream into scripts: whole top-level blocks, or runs of bare statements."""

    def __init__(self) -> None:
        self.buf = ""
        self.depth = 0
        self.block: list[str] = []
        self.bare: list[str] = []

    def feed(self, text: str) -> list[str]:
        self.buf += text
        out: list[str] = []
        *lines, self.buf = self.buf.split("\n")
        for line in lines:
            code = line.split("#", 1)[0].strip() if '"' not in line else line.strip()
            if self.depth == 0 and not _OPEN.match(line):
                if code:
                    self.bare.append(line)
                continue
            if self.depth == 0 and self.bare:
                out.append("\n".join(self.bare) + "\n")
                self.bare = []
            self.block.append(line)
            if _OPEN.match(line):
                self.depth += 1
            elif _END.match(line):
                self.depth -= 1
            if self.depth == 0:
                out.append("\n".join(self.block) + "\n")
                self.block = []
        if self.depth == 0 and self.bare:
            out.append("\n".join(self.bare) + "\n")
            self.bare = []
        return out


class ScriptPort(TcpListener):
    """One of 30001/30002/30003: scripts go to ``scripts``; ``messages`` are what it streams."""

    def __init__(
        self, name: str, messages: MessageSource, scripts: ScriptSink, streams_state: bool
    ) -> None:
        super().__init__()
        self.name = name
        self.messages = messages
        self.scripts = scripts
        self.streams_state = streams_state

    def broadcast(self, data: bytes) -> None:
        if not self.streams_state:
            return
        if self.stalled_until and time.monotonic() < self.stalled_until:
            return
        if self.corrupt:
            self.corrupt = False
            data = CORRUPT
        for w in list(self.writers):
            if not w.transport.is_closing():
                w.write(data)

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self.tasks.add(task)
        self.writers.add(writer)
        sender: asyncio.Task[None] | None = None
        try:
            if self.streams_state:
                writer.write(self.messages.version_message())
                sender = asyncio.create_task(self._send_state(writer))
            splitter = ScriptSplitter()
            while True:
                data = await reader.read(65536)
                if not data:
                    break
                for script in splitter.feed(data.decode("utf-8", "replace")):
                    self.scripts.submit_script(script, self.name)
                if len(splitter.buf) + sum(map(len, splitter.block)) > MAX_SCRIPT_BYTES:
                    break
        except (ConnectionError, asyncio.CancelledError):
            pass
        finally:
            if sender is not None:
                sender.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await sender
            self.writers.discard(writer)
            writer.close()
            self.tasks.discard(task)

    async def _send_state(self, writer: asyncio.StreamWriter) -> None:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        k = 0
        while not writer.transport.is_closing():
            if not (self.stalled_until and time.monotonic() < self.stalled_until):
                if self.corrupt:
                    self.corrupt = False
                    writer.write(CORRUPT)
                else:
                    writer.write(self.messages.robot_state_message())
            k += 1
            await asyncio.sleep(max(0.0, t0 + k * STATE_PERIOD_S - loop.time()))
