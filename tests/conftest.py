import os

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("CI", "true")  # no progress output in tests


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
    from windrower_verify.config import default_params
    from windrower_verify.results import build_results
    return build_results(default_params())


@pytest.fixture(scope="session")
def shipped_checked(shipped_results):
    """The shipped results document with the gate's checks filled in (what ``report`` renders)."""
    import copy
    from windrower_verify.config import default_params
    from windrower_verify.gate import run_gate
    return run_gate(default_params(), results=copy.deepcopy(shipped_results)).results_with_checks()
