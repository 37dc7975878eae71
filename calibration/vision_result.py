"""What ``sdi calibrate camera`` and ``hand-eye`` share once their fit is done: the run's id,
its record and PNG (the fit's JSON and every view's data, ``records.py``), and the result
that holds them (``VisionCalibration``; each procedure adds what it writes and checks)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar

from sdi_hw.calibration.records import new_id, record_paths, write_record
from sdi_hw.calibration.views import Survey, ViewOptions, survey_record


class Fit(Protocol):
    def to_json(self) -> dict[str, Any]: ...


F = TypeVar("F", bound=Fit)


@dataclass(frozen=True)
class VisionCalibration(Generic[F]):
    """One run: its id, the fit, the survey behind it, where its record and PNG went."""

    cal_id: str
    fit: F
    survey: Survey
    record: Path
    png: Path

    def to_json(self) -> dict[str, Any]:
        return {"id": self.cal_id, **self.fit.to_json(), "record": str(self.record)}


def record_run(
    procedure: str,
    fit: Fit,
    sv: Survey,
    opts: ViewOptions,
    out_dir: str | Path,
    draw: Callable[[Path, str], object],
) -> tuple[str, Path, Path]:
    """A new id (named as the ``[calibration]`` key), the PNG drawn by ``draw(path, title)``,
    the record written; the id and both paths."""
    cal_id = new_id(procedure.replace("-", "_"))
    record, png = record_paths(out_dir, cal_id)
    draw(png, f"sdi calibrate {procedure}: {cal_id}")
    body = {**fit.to_json(), **survey_record(sv, opts), "png": str(png)}
    write_record(record, cal_id, procedure, body)
    return cal_id, record, png
