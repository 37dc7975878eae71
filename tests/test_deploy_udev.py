"""``deploy/99-sdi-hw.rules``: a syntax check of udev rules of its own (keys, operators,
quoting, the ``ATTR{…}``/``ENV{…}`` forms; tried on bad rules it must catch), what the rules
must do (stable names by serial number, the FTDI latency timer at 1 ms, group access), and
``udevadm verify`` where this machine's udev has it."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(30)

RULES = Path(__file__).resolve().parents[1] / "deploy" / "99-sdi-hw.rules"

MATCH, ASSIGN = ("==", "!="), ("=", "+=", "-=", ":=")
#: udev(7): key → (operators allowed, attribute: "required" / "optional" / "none").
KEYS: dict[str, tuple[tuple[str, ...], str]] = {
    **{
        k: (MATCH, "none")
        for k in (
            "ACTION",
            "DEVPATH",
            "KERNEL",
            "KERNELS",
            "SUBSYSTEM",
            "SUBSYSTEMS",
            "DRIVER",
            "DRIVERS",
            "TAGS",
            "PROGRAM",
            "RESULT",
        )
    },
    "ATTRS": (MATCH, "required"),
    "CONST": (MATCH, "required"),
    "TEST": (MATCH, "optional"),
    **{k: (MATCH + ASSIGN, "none") for k in ("NAME", "SYMLINK", "TAG")},
    **{k: (MATCH + ASSIGN, "required") for k in ("ATTR", "SYSCTL", "ENV")},
    **{k: (ASSIGN, "none") for k in ("OWNER", "GROUP", "MODE", "LABEL", "GOTO", "OPTIONS")},
    "SECLABEL": (ASSIGN, "required"),
    "IMPORT": (ASSIGN, "required"),
    "RUN": (ASSIGN, "optional"),
}
_PAIR = re.compile(
    r'\s*(?P<key>[A-Z_]+)(?:\{(?P<attr>[^{}"]*)\})?\s*(?P<op>==|!=|\+=|-=|:=|=)\s*'
    r'"(?P<value>(?:[^"\\]|\\.)*)"\s*(?P<end>,?)'
)


def rule_lines(text: str) -> list[tuple[int, str]]:
    """(line number, rule) with ``\\`` continuations joined, comments and blanks left out."""
    out, pending, start = [], "", 0
    for n, raw in enumerate(text.splitlines(), 1):
        if not pending and (not raw.strip() or raw.lstrip().startswith("#")):
            continue
        start = start or n
        if raw.endswith("\\"):
            pending += raw[:-1]
            continue
        out.append((start, pending + raw))
        pending, start = "", 0
    return out


def check_rule(rule: str) -> list[str]:
    """What is wrong with one rule (empty when nothing)."""
    errors, pos, pairs = [], 0, []
    rule = rule.rstrip()
    while pos < len(rule):
        m = _PAIR.match(rule, pos)
        if m is None:
            return [f'cannot read a KEY op "value" pair at column {pos + 1}: {rule[pos:]!r}']
        pairs.append(m)
        pos = m.end()
        if m["end"] == "" and pos < len(rule):
            return [f"missing comma before column {pos + 1}"]
    if rule.endswith(","):
        errors.append("a trailing comma")
    for m in pairs:
        key, attr, op, value = m["key"], m["attr"], m["op"], m["value"]
        if key not in KEYS:
            errors.append(f"unknown key {key}")
            continue
        ops, form = KEYS[key]
        if op not in ops:
            errors.append(f"{key} takes {' '.join(ops)}, not {op}")
        if form == "required" and not attr:
            errors.append(f"{key} needs a {{name}}: {key}{{...}}")
        if form == "none" and attr is not None:
            errors.append(f"{key} takes no {{name}}")
        if key == "MODE" and not re.fullmatch(r"0?[0-7]{3}", value):
            errors.append(f"MODE {value!r} is not an octal mode")
        if key == "SYMLINK" and value.startswith("/"):
            errors.append("SYMLINK is relative to /dev")
    if not any(m["op"] in MATCH for m in pairs):
        errors.append("no match key: the rule would apply to every device")
    if not any(m["op"] in ASSIGN for m in pairs):
        errors.append("no assignment: the rule does nothing")
    return errors


def parsed(rule: str) -> dict[str, str]:
    """``KEY{attr}op`` → value, for the checks of what the rules do."""
    pairs = _PAIR.finditer(rule)
    return {f"{m['key']}{{{m['attr']}}}" if m["attr"] else m["key"]: m["value"] for m in pairs}


def test_every_rule_reads_as_udev_syntax() -> None:
    lines = rule_lines(RULES.read_text())
    assert len(lines) >= 3
    bad = [f"line {n}: {e}" for n, rule in lines for e in check_rule(rule)]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize(
    ("rule", "error"),
    [
        ('SUBSYSTEM="tty", SYMLINK+="x"', "SUBSYSTEM takes == !=, not ="),
        ('KERNEL=="ttyUSB*", SYMLINK+=robotiq_2f', "cannot read"),
        ('KERNEL=="ttyUSB*" MODE="0660"', "missing comma"),
        ('KERNEL=="ttyUSB*", GROUP=="dialout"', "GROUP takes = += -= :=, not =="),
        ('ATTRS=="0403", MODE="0660"', "ATTRS needs a {name}"),
        ('KERNEL{x}=="tty*", MODE="0660"', "KERNEL takes no {name}"),
        ('KERNEL=="tty*", MODE="rw"', "MODE 'rw' is not an octal mode"),
        ('KERNEL=="tty*", SYMLINK+="/dev/x"', "SYMLINK is relative to /dev"),
        ('BOGUS=="1", MODE="0660"', "unknown key BOGUS"),
        ('SYMLINK+="robotiq_2f"', "no match key"),
        ('ATTRS{serial}=="A1"', "no assignment"),
        ('KERNEL=="tty*", ENV{ID_X}="1",', "a trailing comma"),
        ('KERNEL=="tty*", MODE="0660', "cannot read"),
    ],
)
def test_the_check_catches_bad_rules(rule: str, error: str) -> None:
    assert any(error in e for e in check_rule(rule)), check_rule(rule)


def test_continuations_and_env_forms_read() -> None:
    text = '# c\nKERNEL=="ttyUSB*", \\\n  ENV{ID_SERIAL}=="x", ENV{SDI}="1"\n'
    ((n, rule),) = rule_lines(text)
    assert n == 2 and check_rule(rule) == []


def test_the_rules_name_both_adapters_by_serial_and_set_the_latency_timer() -> None:
    rules = [parsed(r) for _, r in rule_lines(RULES.read_text())]
    names = {r["SYMLINK"]: r for r in rules if "SYMLINK" in r}
    assert set(names) == {"robotiq_2f", "robotiq_ft300"}
    serials = set()
    for rule in names.values():
        assert rule["SUBSYSTEM"] == "tty" and rule["ATTRS{idVendor}"] == "0403"
        assert rule["GROUP"] == "dialout" and rule["MODE"] == "0660"
        assert rule["TAG"] == "systemd"  # dev-robotiq_2f.device, for the unit if wanted
        serials.add(rule["ATTRS{serial}"])
    assert len(serials) == 2 and all(s.startswith("REPLACE-WITH-") for s in serials)
    latency = [r for r in rules if "ATTR{latency_timer}" in r]
    assert {r["ATTRS{serial}"] for r in latency} == serials
    for rule in latency:
        assert rule["ATTR{latency_timer}"] == "1"
        assert (rule["ACTION"], rule["SUBSYSTEM"], rule["DRIVER"]) == (
            "add",
            "usb-serial",
            "ftdi_sio",
        )


def _udevadm_verify() -> str | None:
    tool = shutil.which("udevadm")
    if tool is None:
        return None
    probe = subprocess.run([tool, "verify", "--help"], capture_output=True, timeout=10)
    return tool if probe.returncode == 0 else None


@pytest.mark.skipif(
    _udevadm_verify() is None, reason="no `udevadm verify` here (udev of systemd 253 or later)"
)
def test_udevadm_verify_passes_where_it_exists() -> None:
    tool = _udevadm_verify()
    assert tool is not None
    done = subprocess.run([tool, "verify", str(RULES)], capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, done.stdout + done.stderr
