"""The committed report under reports/ is the report of the shipped design.

CI regenerates it and fails when the committed one is stale.  The tool and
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
FILES = ("index.html", "report.md", "results.json", "sensitivity.json")


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory, shipped_checked):
    """The report of the shipped design rendered from this session's results document, with
    the tool versions the committed report records (so that only a change of code or
    configuration makes it stale)."""
    if not (REPORTS / "results.json").exists():
        pytest.fail("reports/results.json is missing: run `windrower-verify report --out reports` and commit it")
    committed = json.loads((REPORTS / "results.json").read_text())
    out = tmp_path_factory.mktemp("report")
    doc = copy.deepcopy(shipped_checked)
    doc["versions"] = committed["versions"]
    if (REPORTS / "sensitivity.json").exists():  # the committed study, as `report --sensitivity` attaches it
        from windrower_verify.sensitivity import attach
        doc = attach(doc, REPORTS / "sensitivity.json")
    render_report(doc, out)
    return out


@pytest.mark.parametrize("name", FILES)
def test_committed_report_is_current(regenerated, name):
    new = (regenerated / name).read_bytes()
    old = (REPORTS / name).read_bytes()
    assert new == old, (f"reports/{name} is stale: regenerate with `windrower-verify report --out reports` "
                        "and commit the result")


def test_committed_figures_are_current(regenerated):
    new = sorted(p.name for p in (regenerated / "figures").iterdir())
    for name in new:
        assert (REPORTS / "figures" / name).read_bytes() == (regenerated / "figures" / name).read_bytes(), (
            f"reports/figures/{name} is stale: regenerate with `windrower-verify report --out reports`")
