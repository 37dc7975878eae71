"""The register bank: RTDE's general-purpose registers and the inputs' ownership.

Inputs are written by RTDE input packages and read by URScript; outputs the other way round.
An input is owned by one RTDE connection at a time (another one's setup gets ``IN_USE``),
and the time of each input's last write feeds ``rtde_set_watchdog``.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from sdi_hw.fakes.ur.ports import Clocked

#: Register counts of each kind (the same for inputs and outputs).
N_INT_REGISTERS = 48
N_DOUBLE_REGISTERS = 48
N_BIT_REGISTERS = 128


class RegisterBank:
    """The registers, their owners and update times; the RTDE server's input side.

    ``on_speed_slider`` receives the speed fraction an input package sets (through
    ``speed_slider_fraction`` with bit 0 of ``speed_slider_mask``), clamped to [0, 1].
    """

    def __init__(
        self,
        clock: Clocked,
        on_speed_slider: Callable[[float], None],
        release_delay_s: float = 0.0,
    ) -> None:
        self.clock = clock
        self.on_speed_slider = on_speed_slider
        #: How long a closed connection's inputs stay owned (spec §1.5).
        self.release_delay_s = release_delay_s
        self.in_int = [0] * N_INT_REGISTERS
        self.in_double = [0.0] * N_DOUBLE_REGISTERS
        #: The RTDE input ``external_force_torque`` (flange frame; ``ft_rtde_input_enable``).
        self.external_ft = [0.0] * 6
        self.in_bool = [False] * N_BIT_REGISTERS
        self.out_int = [0] * N_INT_REGISTERS
        self.out_double = [0.0] * N_DOUBLE_REGISTERS
        self.out_bool = [False] * N_BIT_REGISTERS
        self.input_owner: dict[str, object] = {}
        #: ``time.monotonic()`` of each input's last write.
        self.input_updated: dict[str, float] = {}

    def input_free(self, name: str, conn: object) -> bool:
        owner = self.input_owner.get(name)
        return owner is None or owner is conn

    def claim_input(self, name: str, conn: object) -> None:
        self.input_owner[name] = conn

    def release_inputs(self, conn: object) -> None:
        """A connection closed: free its inputs (after ``release_delay_s``, as a real
        controller may hold them for a moment, spec §1.5)."""

        def release() -> None:
            for n in [n for n, c in self.input_owner.items() if c is conn]:
                del self.input_owner[n]

        if self.release_delay_s > 0:
            asyncio.get_running_loop().call_later(self.release_delay_s, release)
        else:
            release()

    def external_wrench(self) -> np.ndarray:
        """The RTDE input ``external_force_torque`` as sent last (flange frame)."""
        return np.array(self.external_ft)

    def apply_inputs(self, names: list[str], values: list[Any], recipe_id: int) -> None:
        """One input package: write the registers and the speed slider it carries."""
        now = time.monotonic()
        slider_mask = None
        slider: float | None = None
        for n, v in zip(names, values, strict=True):
            self.input_updated[n] = now
            if n.startswith("input_int_register_"):
                self.in_int[int(n[19:])] = v
            elif n.startswith("input_double_register_"):
                self.in_double[int(n[22:])] = v
            elif n.startswith("input_bit_register_"):
                self.in_bool[int(n[19:])] = bool(v)
            elif n == "input_bit_registers0_to_31":
                for i in range(32):
                    self.in_bool[i] = bool(v >> i & 1)
            elif n == "input_bit_registers32_to_63":
                for i in range(32):
                    self.in_bool[32 + i] = bool(v >> i & 1)
            elif n == "external_force_torque":
                self.external_ft = [float(x) for x in v]
            elif n == "speed_slider_mask":
                slider_mask = v
            elif n == "speed_slider_fraction":
                slider = float(v)
        if slider is not None and (slider_mask or 0) & 1:
            self.on_speed_slider(min(1.0, max(0.0, slider)))
        clock = self.clock
        clock.log.add("rtde_input", clock.timestamp, recipe_id=recipe_id, names=names)
