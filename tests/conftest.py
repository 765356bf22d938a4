import os

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("CI", "true")  # no progress output in tests
# One step cache for the session, in a fresh directory removed at its end: the shipped design's
# steps are computed once (by the ``shipped_results`` fixture) and the commands of the tests,
# in-process or as subprocesses, reuse every step whose keys kept their values.  That a cached
# step is byte-identical to a fresh one is tested on every step in tests/test_cache.py; the tests
# that compare two builds for determinism pass ``--no-cache`` (fresh against the fixture's fresh
# build).
import atexit
import shutil
import tempfile

_SESSION_CACHE = tempfile.mkdtemp(prefix="wv-test-cache-")
atexit.register(shutil.rmtree, _SESSION_CACHE, True)
os.environ["WINDROWER_VERIFY_CACHE_DIR"] = _SESSION_CACHE
os.environ.pop("WINDROWER_VERIFY_CACHE", None)


@pytest.fixture(scope="session")
def params():
    from windrower_verify.config import default_params
    return default_params()


@pytest.fixture
def write(tmp_path):
    """Write a TOML file and return its path."""
    def _write(text: str, name: str = "gains.toml"):
        p = tmp_path / name
        p.write_text(text, encoding="utf-8")
        return p
    return _write


@pytest.fixture(scope="session")
def shipped_results():
    """The full results document of the shipped design, built once per test session.
    Tests must not modify it (deep-copy first)."""
    from windrower_verify.cache import StepCache
    from windrower_verify.config import default_params
    from windrower_verify.results import build_results
    return build_results(default_params(), cache=StepCache(_SESSION_CACHE))


@pytest.fixture(scope="session")
def shipped_checked(shipped_results):
    """The shipped results document with the gate's checks filled in (what ``report`` renders)."""
    import copy
    from windrower_verify.config import default_params
    from windrower_verify.gate import run_gate
    return run_gate(default_params(), results=copy.deepcopy(shipped_results)).results_with_checks()


@pytest.fixture(scope="session")
def committed_render(tmp_path_factory, shipped_checked):
    """The report of the shipped design rendered from this session's results document, with
    the run's own keys of ``versions`` (git commit, tool version) taken from the committed
    report, so that a new commit alone does not make it stale; the environment's versions
    stay this environment's (tests/test_committed_report.py compares bytes when they equal
    the committed ones, numbers within tolerances when they do not)."""
    import copy
    import json
    from pathlib import Path
    from windrower_verify.report import render_report
    REPORTS = Path(__file__).resolve().parents[1] / "reports"
    if not (REPORTS / "results.json").exists():
        pytest.fail("reports/results.json is missing: run `windrower-verify report --out reports` and commit it")
    committed = json.loads((REPORTS / "results.json").read_text())
    out = tmp_path_factory.mktemp("report")
    doc = copy.deepcopy(shipped_checked)
    from windrower_verify.environment import RUN_KEYS
    doc["versions"] = {**doc["versions"], **{k: committed.get("versions", {}).get(k) for k in RUN_KEYS}}
    if (REPORTS / "sensitivity.json").exists():  # the committed study, as `report --sensitivity` attaches it
        from windrower_verify.sensitivity import attach
        doc = attach(doc, REPORTS / "sensitivity.json")
    extra = {}
    if (REPORTS / "falsification.json").exists():  # the committed search, as `report --falsification` attaches it
        from windrower_verify.config import default_params
        from windrower_verify.gate import run_gate
        from windrower_verify.results import attach_falsification
        path = REPORTS / "falsification.json"
        doc = attach_falsification(default_params(), doc, path)
        from windrower_verify.report.render import FALSIFICATION_FILE
        doc = run_gate(default_params(), results=doc, replay_file=FALSIFICATION_FILE).results_with_checks()
        extra["falsification.json"] = path.read_bytes()
    render_report(doc, out, extra_files=extra)
    return out


@pytest.fixture(scope="session")
def retuned_gate_document():
    """The gate's results document (scope "gate") of the shipped design with
    ``current.kpi = 12``, computed fresh once per session (the API and the cache tests)."""
    from windrower_verify.config import load_config
    from windrower_verify.results import build_results
    return build_results(load_config(None, ("current.kpi=12",)), scope="gate")
