"""Robotiq devices on serial lines: the 2F gripper (Modbus RTU) and the FT 300 (stream)."""
