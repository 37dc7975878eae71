"""Calibration scripts for the cell (camera intrinsics, hand-eye, gripper stroke, FT bias)."""
