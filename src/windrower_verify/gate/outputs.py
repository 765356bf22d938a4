"""The gate's outputs: the plain or rich table, JUnit XML, the Markdown summary, GitHub
annotations and the results document with its checks.  Functions return text or write the
file they are given; the command decides where anything goes."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .records import FAIL, INCONCLUSIVE, INFO, PASS, WAIVED, GateResult, Check, admissible_text
from .checks import short as _short


_MARK = {PASS: "PASS", FAIL: "FAIL", INCONCLUSIVE: "INCONCLUSIVE", INFO: "INFO", WAIVED: "WAIVED"}


def _detail(c: Check) -> str:
    """A check's detail with where its gain passes (failing single-gain checks)."""
    return c.detail + (f"; {admissible_text(c.admissible)}" if c.admissible else "")


def _verdict_line(res: GateResult) -> str:
    n = res.counts()
    word = "PASSED" if res.passed else "FAILED"
    return (f"gate {word}: {n['passed']} of {n['tests']} checks passed, {n['failures']} failed, "
            f"{n['inconclusive']} inconclusive" + (f", {n['waived']} waived by the policy" if n["waived"] else "")
            + (f", {n['info']} reported without gating" if n["info"] else ""))


def _ordered(res: GateResult) -> list:
    order = {FAIL: 0, INCONCLUSIVE: 1, WAIVED: 2, INFO: 3, PASS: 4}
    return sorted(res.checks, key=lambda c: order[c.status])  # stable: keeps check order within status


def format_table(res: GateResult, *, only_failing: bool = False) -> str:
    """The plain-text table (failing checks first)."""
    rows = [c for c in _ordered(res) if not (only_failing and c.passed)]
    w = max([len(c.id) for c in rows] + [5])
    lines = [f"{'STATUS':<12}  {'CHECK':<{w}}  DETAIL"]
    for c in rows:
        where = f" [{c.key}" + (f", line {c.line}" if c.line else "") + "]" if (c.key and not c.passed) else ""
        lines.append(f"{_MARK[c.status]:<12}  {c.id:<{w}}  {_detail(c)}{where}")
    lines.append("")
    lines.append(_verdict_line(res))
    return "\n".join(lines) + "\n"


def print_table(res: GateResult, file=None) -> None:
    """The table on ``file`` (stdout): rich on a terminal, plain otherwise."""
    file = sys.stdout if file is None else file
    tty = hasattr(file, "isatty") and file.isatty() and not os.environ.get("NO_COLOR")
    if not tty:
        file.write(format_table(res))
        return
    from rich.console import Console
    from rich.table import Table

    con = Console(file=file)
    t = Table(show_lines=False, header_style="bold")
    t.add_column("status", no_wrap=True)
    t.add_column("check", no_wrap=True)
    t.add_column("detail")
    style = {PASS: "green", FAIL: "bold red", INCONCLUSIVE: "bold yellow", INFO: "cyan", WAIVED: "magenta"}
    for c in _ordered(res):
        where = f" [{c.key}" + (f", line {c.line}" if c.line else "") + "]" if (c.key and not c.passed) else ""
        t.add_row(f"[{style[c.status]}]{_MARK[c.status]}[/]", c.id, _detail(c) + where)
    con.print(t)
    con.print(f"[{'green' if res.passed else 'bold red'}]{_verdict_line(res)}[/]")


def junit_xml(res: GateResult, *, elapsed: float = 0.0) -> bytes:
    """JUnit XML: <testsuites><testsuite> with one <testcase> per check; a failed check is
    a <failure>, an inconclusive one an <error> (both with message and text)."""
    import xml.etree.ElementTree as ET

    n = res.counts()
    attrs = {"name": "windrower-verify gate", "tests": str(n["tests"]), "failures": str(n["failures"]),
             "errors": str(n["inconclusive"]), "skipped": str(n["info"] + n["waived"]), "time": f"{elapsed:.3f}"}
    root = ET.Element("testsuites", attrs)
    suite = ET.SubElement(root, "testsuite", dict(attrs, id="0", package="windrower_verify.gate"))
    props = ET.SubElement(suite, "properties")
    ET.SubElement(props, "property", {"name": "config_hash", "value": str(res.config_hash or "")})
    ET.SubElement(props, "property", {"name": "config_file", "value": str(res.config_path or "<paper defaults>")})
    for c in res.checks:
        group = c.id.split(".", 1)[0]
        tc = ET.SubElement(suite, "testcase", {"classname": f"windrower_verify.gate.{group}", "name": c.id,
                                               "time": "0.000"})
        if c.status == FAIL:
            el = ET.SubElement(tc, "failure", {"message": c.detail, "type": "CheckFailed"})
            el.text = _junit_text(c)
        elif c.status == INCONCLUSIVE:
            el = ET.SubElement(tc, "error", {"message": c.detail, "type": "Inconclusive"})
            el.text = _junit_text(c)
        elif c.status == INFO:
            ET.SubElement(tc, "skipped", {"message": "reported, not gated: " + c.detail})
        elif c.status == WAIVED:
            ET.SubElement(tc, "skipped", {"message": "waived by the policy: " + c.detail})
        else:
            out = ET.SubElement(tc, "system-out")
            out.text = c.detail
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def _junit_text(c: Check) -> str:
    parts = [_detail(c)]
    if c.key:
        parts.append(f"key: {c.key}" + (f" (line {c.line})" if c.line else ""))
    if c.value is not None:
        parts.append(f"value: {_short(c.value, 200)}")
    if c.limit is not None:
        parts.append(f"limit: {_short(c.limit, 200)}")
    return "\n".join(parts)


def write_junit(res: GateResult, path: str | Path, *, elapsed: float = 0.0) -> None:
    from ..outputs import atomic_write_bytes
    atomic_write_bytes(path, junit_xml(res, elapsed=elapsed), what="--junit")


def _md_cell(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def summary_markdown(res: GateResult) -> str:
    """The Markdown summary (for --summary and $GITHUB_STEP_SUMMARY)."""
    n = res.counts()
    icon = {PASS: "✅", FAIL: "❌", INCONCLUSIVE: "⚠️", INFO: "ℹ️", WAIVED: "🟣"}
    lines = [f"## windrower-verify gate: {'passed' if res.passed else 'FAILED'}", "",
             f"{icon[PASS if res.passed else FAIL]} {_verdict_line(res)}.", "",
             f"Configuration: `{res.config_path or '<paper defaults>'}` (hash `{(res.config_hash or '')[:16]}`)", ""]
    bad = res.failing()
    if bad:
        lines += ["### Failing checks", "", "| | check | key | detail |", "|---|---|---|---|"]
        for c in bad:
            k = f"`{c.key}`" + (f" (line {c.line})" if c.line else "") if c.key else ""
            lines.append(f"| {icon[c.status]} | `{c.id}` | {k} | {_md_cell(_detail(c))} |")
        lines.append("")
    lines += ["<details><summary>All checks</summary>", "", "| | check | detail |", "|---|---|---|"]
    for c in res.checks:
        lines.append(f"| {icon[c.status]} | `{c.id}` | {_md_cell(_detail(c))} |")
    lines += ["", "</details>", ""]
    return "\n".join(lines)


def write_summary(res: GateResult, path: str | Path, *, append: bool = False) -> None:
    text = summary_markdown(res)
    if append:
        with open(path, "a", encoding="utf-8") as f:
            f.write(text)
        return
    from ..outputs import atomic_write_text
    atomic_write_text(path, text, what="--summary")


def _esc_data(s: str) -> str:
    return s.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def _esc_prop(s: str) -> str:
    return _esc_data(s).replace(":", "%3A").replace(",", "%2C")


def github_annotations(res: GateResult) -> list[str]:
    """``::error file=...,line=...,title=...::message`` for every check that did not pass."""
    out = []
    for c in res.failing():
        props = []
        if res.config_path and c.line:
            props.append(f"file={_esc_prop(res.config_path)}")
            props.append(f"line={c.line}")
        elif res.config_path:
            props.append(f"file={_esc_prop(res.config_path)}")
        props.append(f"title={_esc_prop('windrower-verify ' + c.id)}")
        msg = _detail(c) + (f" [{c.key}]" if c.key else "")
        out.append(f"::error {','.join(props)}::{_esc_data(msg)}")
    return out


def write_results_json(res: GateResult, path: str | Path) -> None:
    from ..results import write_json
    write_json(res.results_with_checks(), path)
