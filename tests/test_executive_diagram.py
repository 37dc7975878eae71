"""docs/executive.md carries the state diagram the machine really has."""

from __future__ import annotations

import re
from pathlib import Path

from sdi_hw.executive.procedure import PHASES
from sdi_hw.executive.states import mermaid_diagram

DOC = Path(__file__).resolve().parents[1] / "docs" / "executive.md"


def test_the_documented_diagram_is_current():
    text = DOC.read_text()
    m = re.search(
        r"<!-- diagram: begin -->\n```mermaid\n(.*?)\n```\n<!-- diagram: end -->", text, re.S
    )
    assert m, "diagram markers missing in docs/executive.md"
    assert m.group(1).strip() == mermaid_diagram().strip(), (
        "regenerate the diagram in docs/executive.md from sdi_hw.executive.states.mermaid_diagram()"
    )


def test_diagram_has_every_phase_and_the_safety_edges():
    d = mermaid_diagram()
    for p in PHASES:
        assert f"{p} --> aborted: abort" in d and f"{p} --> fault: fail | timed_out" in d
    assert "aborted --> retry: retry" in d and "fault --> retry: retry" in d
