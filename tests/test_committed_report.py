"""The committed report under reports/ is the report of the shipped design.

CI regenerates it and fails when the committed one is stale (issue 5).  The tool and
library versions are taken from the committed results.json, so that a different patch
release of a dependency does not count as staleness; any change of code, configuration
or numbers does.
"""

import json
from pathlib import Path

import pytest

from windrower_verify.config import default_params
from windrower_verify.report import cmd_report

REPORTS = Path(__file__).resolve().parents[1] / "reports"
FILES = ("index.html", "report.md", "results.json")


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    if not (REPORTS / "results.json").exists():
        pytest.fail("reports/results.json is missing: run `windrower-verify report --out reports` and commit it")
    committed = json.loads((REPORTS / "results.json").read_text())
    out = tmp_path_factory.mktemp("report")
    assert cmd_report(default_params(), out, pinned_versions=committed["versions"]) == 0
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
