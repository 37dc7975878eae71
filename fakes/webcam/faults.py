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
