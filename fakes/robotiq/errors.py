"""The Robotiq device fakes' errors."""

from __future__ import annotations


class ModbusException(Exception):
    """Raised by a register handler to answer with a Modbus exception code (spec §1.1)."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code
