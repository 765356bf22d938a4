"""Parsing, --help, --version and usage errors happen before any heavy import (issue 24):
they import none of the numerical stack. Checked by the modules loaded, not by a clock."""

import subprocess
import sys

import pytest

HEAVY = ("numpy", "scipy", "numba", "matplotlib", "control", "sympy", "cvxpy", "flint")

_PROBE = r"""
import sys
from windrower_verify import cli
code = cli.main(sys.argv[1:])
heavy = sorted(m for m in sys.modules if m.split(".")[0] in {HEAVY})
print("HEAVY:" + ",".join(heavy))
sys.exit(code)
"""


@pytest.mark.parametrize("argv, code", [
    (["--help"], 0), (["--version"], 0), (["gate", "--help"], 0), (["analyze", "--bogus"], 2),
    (["rlocus", "current", "--branch", "2", "--out", "x.svg"], 2), (["gate", "--set", "no.such.key=1"], 2),
    (["sweep", "current"], 2),
])
def test_no_heavy_import_before_the_work(argv, code, tmp_path):
    p = subprocess.run([sys.executable, "-c", _PROBE.replace("{HEAVY}", repr(set(HEAVY))), *argv],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert p.returncode == code, p.stderr[-500:]
    heavy = [line for line in p.stdout.splitlines() if line.startswith("HEAVY:")][-1].removeprefix("HEAVY:")
    if heavy:
        pytest.fail(f"{argv}: imported {heavy[:300]}")
