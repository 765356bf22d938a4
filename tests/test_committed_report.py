"""The committed report under reports/ is the report of the shipped design.

CI regenerates it and fails when the committed one is stale.  This is also the report's
determinism test: a render in this process must give the bytes a render in an earlier
process (the one that wrote reports/) gave.  The tool and
library versions are taken from the committed results.json, so that a different patch
release of a dependency does not count as staleness; any change of code, configuration
or numbers does.
"""

import copy
import json
from pathlib import Path

import pytest

from windrower_verify.report import render_report

REPORTS = Path(__file__).resolve().parents[1] / "reports"
FILES = ("index.html", "report.md", "results.json", "sensitivity.json", "falsification.json")


@pytest.fixture(scope="module")
def regenerated(committed_render):
    """The report of the shipped design rendered in this session as the committed one is
    (conftest's ``committed_render``)."""
    return committed_render


REGENERATE = ("regenerate with `windrower-verify report --out reports --sensitivity reports/sensitivity.json` "
              "and commit the result")


def _first_difference(old: bytes, new: bytes) -> str:
    """Where two files first differ, as line number and both lines (cut to 200 characters):
    a short message, never a diff of megabytes (which pytest's assertion rewriting would
    compute for minutes)."""
    a, b = old.decode("utf-8", "replace").splitlines(), new.decode("utf-8", "replace").splitlines()
    for i, (x, y) in enumerate(zip(a, b)):
        if x != y:
            return f"line {i + 1}: committed {x[:200]!r}, regenerated {y[:200]!r}"
    return f"the committed file has {len(a)} lines, the regenerated one {len(b)}"


def _check(old_path: Path, new_path: Path, shown: str) -> None:
    if not old_path.exists():
        pytest.fail(f"{shown} is missing: {REGENERATE}")
    old, new = old_path.read_bytes(), new_path.read_bytes()
    if old != new:
        pytest.fail(f"{shown} is stale ({_first_difference(old, new)}): {REGENERATE}")


@pytest.mark.parametrize("name", FILES)
def test_committed_report_is_current(regenerated, name):
    if not (regenerated / name).exists():
        pytest.fail(f"the regenerated report has no {name}")
    _check(REPORTS / name, regenerated / name, f"reports/{name}")


def test_committed_figures_are_current(regenerated):
    new = sorted(p.name for p in (regenerated / "figures").iterdir())
    old = sorted(p.name for p in (REPORTS / "figures").iterdir() if p.name.split(".", 1)[0] in
                 ("rlocus", "step", "sweep", "sim"))
    assert new == old, f"reports/figures/ holds other figures than the report draws: {REGENERATE}"
    for name in new:
        _check(REPORTS / "figures" / name, regenerated / "figures" / name, f"reports/figures/{name}")
