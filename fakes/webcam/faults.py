"""Fault hooks of the webcam fake: a stall, black frames, an occluded tag, a wrong tag id."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field


@dataclass
class WebcamFaults:
    """Thread-safe switches read by the render loop and the HTTP handlers on every frame."""

    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _stalled: bool = False
    _black: bool = False
    _occluded: set[int] = field(default_factory=set)
    _wrong_ids: dict[int, int] = field(default_factory=dict)
    _drop_generation: int = 0

    def stall(self, on: bool = True) -> None:
        """Stop sending frames (connections stay open and silent, like a hung camera)."""
        with self._lock:
            self._stalled = on

    def black(self, on: bool = True) -> None:
        """Send all-black frames (lens cap, dead sensor)."""
        with self._lock:
            self._black = on

    def occlude(self, tag_id: int, on: bool = True) -> None:
        """Cover half of this tag with a background-coloured patch, so it cannot be decoded."""
        with self._lock:
            (self._occluded.add if on else self._occluded.discard)(tag_id)

    def wrong_id(self, tag_id: int, shown_id: int | None) -> None:
        """Print ``shown_id`` where ``tag_id`` should be (None puts the right tag back)."""
        with self._lock:
            if shown_id is None:
                self._wrong_ids.pop(tag_id, None)
            else:
                self._wrong_ids[tag_id] = shown_id

    def drop_clients(self) -> None:
        """Close every open stream connection once (clients must reconnect)."""
        with self._lock:
            self._drop_generation += 1

    def clear(self) -> None:
        """Every fault off."""
        with self._lock:
            self._stalled = self._black = False
            self._occluded.clear()
            self._wrong_ids.clear()

    def apply_query(self, query: dict[str, list[str]]) -> None:
        """Apply ``/faults?...`` parameters: ``stall=1``, ``black=0``, ``occlude=2``,
        ``unocclude=2``, ``wrong_id=2:5`` (``2:`` restores), ``drop=1``, ``clear=1``.

        Raises ValueError naming the parameter on anything else.
        """
        for key, values in query.items():
            for value in values:
                try:
                    if key == "clear" and _flag(value):
                        self.clear()
                    elif key == "stall":
                        self.stall(_flag(value))
                    elif key == "black":
                        self.black(_flag(value))
                    elif key == "occlude":
                        self.occlude(int(value))
                    elif key == "unocclude":
                        self.occlude(int(value), on=False)
                    elif key == "wrong_id":
                        tag, _, shown = value.partition(":")
                        self.wrong_id(int(tag), int(shown) if shown else None)
                    elif key == "drop" and _flag(value):
                        self.drop_clients()
                    elif key not in ("clear", "drop"):
                        raise ValueError("unknown fault")
                except ValueError:
                    raise ValueError(f"bad fault parameter {key}={value!r}") from None

    def state(self) -> dict[str, object]:
        """The current switches, for ``/faults`` replies."""
        with self._lock:
            return {
                "stall": self._stalled,
                "black": self._black,
                "occluded": sorted(self._occluded),
                "wrong_ids": {str(k): v for k, v in sorted(self._wrong_ids.items())},
                "drops": self._drop_generation,
            }

    # --- read side ------------------------------------------------------------------------
    @property
    def stalled(self) -> bool:
        with self._lock:
            return self._stalled

    @property
    def is_black(self) -> bool:
        with self._lock:
            return self._black

    @property
    def drop_generation(self) -> int:
        with self._lock:
            return self._drop_generation

    def shown_id(self, tag_id: int) -> int:
        with self._lock:
            return self._wrong_ids.get(tag_id, tag_id)

    def is_occluded(self, tag_id: int) -> bool:
        with self._lock:
            return tag_id in self._occluded


def _flag(value: str) -> bool:
    if value in ("1", "true", "on"):
        return True
    if value in ("0", "false", "off"):
        return False
    raise ValueError(value)
