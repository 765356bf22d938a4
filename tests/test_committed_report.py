"""The committed report under reports/ is the report of the shipped design.

CI regenerates it (conftest's ``committed_render``) and fails when the committed one is
stale, in two strengths:

* in the committed report's own environment (every package version, the BLAS and its
  kernel, the processor: ``environment.fingerprint`` of its ``versions``), which the lock
  file reproduces on a machine like the one that wrote it, every file byte for byte: the
  determinism test across processes;
* in any other environment (newer packages than the lock's, another BLAS kernel), the
  results document with verdicts, statuses, counts and exact bound texts equal and every
  other number within the tolerance of its kind (``reproducibility.TOLERANCES``); the pages
  with the same words and their numbers within those tolerances or one printed unit; the
  figures by their data (``figure_data`` of the results) and by their names.

The git commit and the tool version are the run's, not the environment's: the render takes
them from the committed results.json, so that a new commit alone does not count as staleness.
"""

import json
from pathlib import Path

import pytest

from windrower_verify.environment import fingerprint
from windrower_verify.reproducibility import TOLERANCES, compare_documents, compare_text, strip_figures

REPORTS = Path(__file__).resolve().parents[1] / "reports"
PAGES = ("index.html", "report.md")
INPUTS = ("sensitivity.json", "falsification.json")  # attached inputs: their bytes in any environment
FIGURE_KINDS = ("rlocus", "step", "sweep", "sim")

REGENERATE = ("regenerate with `windrower-verify report --out reports --falsification reports/falsification.json` "
              "(and `--sensitivity reports/sensitivity.json` when a study is committed) in the locked environment "
              "(README) and commit the result")


@pytest.fixture(scope="module")
def regenerated(committed_render):
    return committed_render


@pytest.fixture(scope="module")
def committed_doc():
    return json.loads((REPORTS / "results.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def regenerated_doc(regenerated):
    return json.loads((regenerated / "results.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def same_environment(committed_doc, regenerated_doc):
    return fingerprint(committed_doc.get("versions", {})) == fingerprint(regenerated_doc.get("versions", {}))


def _first_difference(old: bytes, new: bytes) -> str:
    """Where two files first differ, as line number and both lines (cut to 200 characters):
    a short message, never a diff of megabytes (which pytest's assertion rewriting would
    compute for minutes)."""
    a, b = old.decode("utf-8", "replace").splitlines(), new.decode("utf-8", "replace").splitlines()
    for i, (x, y) in enumerate(zip(a, b)):
        if x != y:
            return f"line {i + 1}: committed {x[:200]!r}, regenerated {y[:200]!r}"
    return f"the committed file has {len(a)} lines, the regenerated one {len(b)}"


def _check_bytes(old_path: Path, new_path: Path, shown: str) -> None:
    if not old_path.exists():
        pytest.fail(f"{shown} is missing: {REGENERATE}")
    if not new_path.exists():
        pytest.fail(f"the regenerated report has no {shown}")
    old, new = old_path.read_bytes(), new_path.read_bytes()
    if old != new:
        pytest.fail(f"{shown} is stale ({_first_difference(old, new)}): {REGENERATE}")


def test_committed_results_agree_within_tolerances(committed_doc, regenerated_doc):
    """In any environment: the same verdicts, and the numbers within their kinds' tolerances."""
    diffs = compare_documents(committed_doc, regenerated_doc, limit=5)
    assert not diffs, ("reports/results.json is stale: " + "; ".join(str(d) for d in diffs) + f": {REGENERATE}")


def test_committed_report_is_byte_identical_in_its_environment(regenerated, same_environment, committed_doc):
    """In the committed report's environment (the lock on a like machine): every byte."""
    if not same_environment:
        pytest.skip("another environment than the committed report's (package versions or BLAS kernel differ): "
                    "compared within tolerances instead")
    for name in ("results.json", *PAGES):
        _check_bytes(REPORTS / name, regenerated / name, f"reports/{name}")
    for name in sorted(p.name for p in (regenerated / "figures").iterdir()):
        _check_bytes(REPORTS / "figures" / name, regenerated / "figures" / name, f"reports/figures/{name}")


@pytest.mark.parametrize("name", INPUTS)
def test_committed_inputs_are_current(regenerated, name):
    if not (REPORTS / name).exists() and not (regenerated / name).exists():
        pytest.skip(f"no reports/{name} is committed (the report says it is not attached)")
    _check_bytes(REPORTS / name, regenerated / name, f"reports/{name}")


@pytest.mark.parametrize("name", PAGES)
def test_committed_pages_agree_within_tolerances(regenerated, name):
    """The pages' words equal and their numbers within tolerance, figures aside (compared by
    their data in results.json)."""
    old = strip_figures((REPORTS / name).read_text(encoding="utf-8"))
    new = strip_figures((regenerated / name).read_text(encoding="utf-8"))
    if old == new:
        return
    tol = next(t for t in TOLERANCES if t.kind == "simulated metric")  # the loosest kind a page prints
    for i, (a, b) in enumerate(zip(old.splitlines(), new.splitlines())):
        d = compare_text(a, b, tol, f"reports/{name}, line {i + 1}")
        if d is not None:
            pytest.fail(f"{d}: {REGENERATE}")
    assert len(old.splitlines()) == len(new.splitlines()), f"reports/{name} has another number of lines: {REGENERATE}"


def test_committed_figures_are_the_ones_drawn(regenerated):
    new = sorted(p.name for p in (regenerated / "figures").iterdir())
    old = sorted(p.name for p in (REPORTS / "figures").iterdir() if p.name.split(".", 1)[0] in FIGURE_KINDS)
    assert new == old, f"reports/figures/ holds other figures than the report draws: {REGENERATE}"
