"""Protocol-level fakes of the cell's devices, and the world they all see.

A fake speaks its device's wire protocol (TCP, a pseudo-terminal, HTTP) and never imports
``drivers/``: a fake and a driver meet only on the wire, so each is a check of the other.
"""
