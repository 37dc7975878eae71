"""Calibration procedures for a new cell, one module per procedure (``sdi calibrate NAME``).

``ft`` (``ft.py`` on ``ft_fit.py``): the FT 300's bias and the payload below it. ``camera``
and ``hand-eye`` (``camera.py`` on ``camera_fit.py``, ``hand_eye.py`` on ``hand_eye_fit.py``):
the camera's intrinsics and its mount, from a ChArUco board seen in a survey of views around
it (``views.py``, ``board_detect.py``, ``vision_result.py``, ``vision_plot.py``). The shared
parts: the operator's go-ahead and bounded moves (``motion.py``), the dated JSON record and
its id (``records.py``), the cell file updated in place (``cell_file.py``). A procedure never
reads anything a real cell would not offer (not the simulated cell's truth or view poses).
"""
