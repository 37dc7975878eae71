"""Robotiq 2F gripper and FT 300 fakes on pseudo-terminals (written from specs/robotiq.md)."""
