"""The simulated cell's fault schedule: a faults file read and checked (``load_faults``), and the
scheduler that calls the fakes' fault hooks at a time, on a world event or on the entry of one
of the executive's states (``FaultScheduler``).

A faults file is a list of ``[[fault]]`` entries (``docs/world.md``)::

    [[fault]]
    at_s = 12.0                 # seconds after the cell started ...
    device = "ur"               # ur | gripper | ft300 | webcam | world
    hook = "protective_stop"
    [[fault]]
    on = "part_grasped"         # ... or on a world event: part_grasped | part_released |
    device = "gripper"          #     part_dropped | part_inserted
    hook = "slip_part"
    delay_s = 2.0               # optional, after the event (or the state's entry)
    args = {}                   # keyword arguments of the hook
    [[fault]]
    on_state = "tilt"           # ... or on the entry of an executive's state (relayed by the
    device = "ft300"            #     run over the cell's control channel, fakes/cell_control.py)
    hook = "unplug"
    every_entry = false         # true: on every entry (a retry's too), not only the first

The state names are the core's (``sdi_hw.run_states``): the fakes never import the executive.
"""

from __future__ import annotations

import asyncio
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from sdi_hw.errors import ConfigError
from sdi_hw.run_states import STATES

DEVICES = ("ur", "gripper", "ft300", "webcam", "world")
EVENTS = ("part_grasped", "part_released", "part_dropped", "part_inserted")
#: How often the fault scheduler looks at the world for events (s): the 2F polls at 100 Hz.
EVENT_POLL_S = 0.01
_KEYS = frozenset({"device", "hook", "at_s", "on", "on_state", "delay_s", "every_entry", "args"})


@dataclass(frozen=True)
class Fault:
    """One scheduled call of a fake's fault hook."""

    device: str
    hook: str
    at_s: float | None = None
    on: str | None = None
    delay_s: float = 0.0
    args: dict[str, Any] = field(default_factory=dict)
    on_state: str | None = None
    every_entry: bool = False

    @property
    def name(self) -> str:
        return f"{self.device}.{self.hook}"


class Fired(NamedTuple):
    """A fault hook called: seconds after the cell started, the fault, the system's monotonic
    clock then (the same clock in every process: compare it with a run record's times), and
    the executive's state last relayed to the cell (None: none relayed)."""

    at_s: float
    fault: Fault
    t_mono: float
    state: str | None


def load_faults(path: str | Path) -> list[Fault]:
    """Read and check a faults file (``ConfigError`` naming the entry and what is wrong)."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read faults file {p}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    unknown = set(data) - {"fault"}
    if unknown:
        raise ConfigError(f"{p}: unknown key '{sorted(unknown)[0]}' (only [[fault]] entries)")
    return [parse_fault(entry, f"{p}: fault[{i}]") for i, entry in enumerate(data.get("fault", []))]


def parse_fault(entry: dict[str, Any], where: str = "fault") -> Fault:
    """One ``[[fault]]`` entry (or a control channel's ``fire`` request) as a ``Fault``."""
    extra = set(entry) - _KEYS
    if extra:
        raise ConfigError(f"{where}: unknown key '{sorted(extra)[0]}'")
    device, hook = entry.get("device"), entry.get("hook")
    if device not in DEVICES:
        raise ConfigError(f"{where}: key 'device' = {device!r}: one of {', '.join(DEVICES)}")
    if not isinstance(hook, str) or not hook or hook.startswith("_"):
        raise ConfigError(f"{where}: key 'hook' = {hook!r}: a public hook name")
    at_s, on, on_state = entry.get("at_s"), entry.get("on"), entry.get("on_state")
    if sum(x is not None for x in (at_s, on, on_state)) != 1:
        raise ConfigError(f"{where}: give exactly one of 'at_s', 'on' or 'on_state'")
    if at_s is not None and (not isinstance(at_s, int | float) or at_s < 0):
        raise ConfigError(f"{where}: key 'at_s' = {at_s!r}: a time >= 0 s")
    if on is not None and on not in EVENTS:
        raise ConfigError(f"{where}: key 'on' = {on!r}: one of {', '.join(EVENTS)}")
    if on_state is not None and on_state not in STATES:
        raise ConfigError(
            f"{where}: key 'on_state' = {on_state!r}: a state of the executive, one of "
            + ", ".join(STATES)
        )
    delay = entry.get("delay_s", 0.0)
    if not isinstance(delay, int | float) or isinstance(delay, bool) or not 0 <= delay < 1e6:
        raise ConfigError(f"{where}: key 'delay_s' = {delay!r}: a time >= 0 s")
    every = entry.get("every_entry", False)
    if not isinstance(every, bool):
        raise ConfigError(f"{where}: key 'every_entry' = {every!r}: true or false")
    if every and on_state is None:
        raise ConfigError(f"{where}: key 'every_entry' needs 'on_state'")
    args = entry.get("args", {})
    if not isinstance(args, dict):
        raise ConfigError(f"{where}: key 'args' = {args!r}: a table of keyword arguments")
    return Fault(
        device,
        hook,
        None if at_s is None else float(at_s),
        on,
        float(delay),
        args,
        on_state,
        every,
    )


class FaultScheduler:
    """Fires ``faults`` through ``fire`` (a hook's call) when due: ``run()`` is the task of the
    timed and world-event faults (``events()`` polled every ``EVENT_POLL_S``);
    ``state_entered(name)`` is told each state the executive enters (the control channel) and
    fires that state's faults, after their ``delay_s``, once unless ``every_entry``."""

    def __init__(
        self,
        faults: list[Fault],
        fire: Callable[[Fault], None],
        events: Callable[[], dict[str, bool]],
    ) -> None:
        self.faults = list(faults)
        self._fire_hook = fire
        self._events = events
        self._t0 = time.monotonic()
        #: Every hook called so far (the schedule's and the control channel's).
        self.fired: list[Fired] = []
        self.fired_event = asyncio.Event()
        #: The executive's state last relayed, and every entry so far (name, monotonic).
        self.state: str | None = None
        self.entries: list[tuple[str, float]] = []
        self._triggered: set[int] = set()
        self._pending: list[asyncio.TimerHandle] = []

    async def run(self) -> None:
        """The timed and world-event faults, until each has fired."""
        loop = asyncio.get_running_loop()
        self._t0 = time.monotonic()
        t0 = loop.time()
        timed = [f for f in self.faults if f.at_s is not None]
        waiting = [f for f in self.faults if f.on is not None]
        prev = self._events()
        due: list[tuple[float, Fault]] = [(t0 + (f.at_s or 0.0), f) for f in timed]
        while due or waiting:
            now = loop.time()
            events = self._events()
            for f in list(waiting):
                if f.on is not None and events[f.on] and not prev[f.on]:
                    waiting.remove(f)
                    due.append((now + f.delay_s, f))
            prev = events
            for item in sorted(due, key=lambda x: x[0]):
                if item[0] <= now:
                    due.remove(item)
                    self.fire(item[1])
            await asyncio.sleep(EVENT_POLL_S)

    def state_entered(self, state: str) -> list[Fault]:
        """The executive entered ``state``: schedule its faults; returns those scheduled."""
        if state not in STATES:
            raise ConfigError(
                f"state {state!r}: a state of the executive, one of " + ", ".join(STATES)
            )
        self.state = state
        self.entries.append((state, time.monotonic()))
        loop = asyncio.get_running_loop()
        out = []
        for i, f in enumerate(self.faults):
            if f.on_state != state or (i in self._triggered and not f.every_entry):
                continue
            self._triggered.add(i)
            out.append(f)
            if f.delay_s <= 0:
                self.fire(f)
            else:
                self._pending.append(loop.call_later(f.delay_s, self.fire, f))
        return out

    def fire(self, fault: Fault) -> Fired:
        """Call the fault's hook now and log it."""
        self._fire_hook(fault)
        now = time.monotonic()
        done = Fired(now - self._t0, fault, now, self.state)
        self.fired.append(done)
        self.fired_event.set()
        return done

    def cancel(self) -> None:
        """Drop the delayed state faults not fired yet."""
        for h in self._pending:
            h.cancel()
        self._pending.clear()

    def fired_json(self) -> list[dict[str, Any]]:
        """The fired hooks as JSON (the control channel's ``fired``, ``final_report``)."""
        return [
            {
                "device": f.fault.device,
                "hook": f.fault.hook,
                "args": f.fault.args,
                "at_s": f.at_s,
                "t": f.t_mono,
                "state": f.state,
            }
            for f in self.fired
        ]
