"""The certificate checker (certcheck) and `windrower-verify certify`: its import graph, the
shipped document's certificates, and a tampered certificate of each kind (issue 22)."""

import copy
import json
import subprocess
import sys

import pytest

from windrower_verify import catalogue, certcheck
from windrower_verify.cli import main

import textbook


def test_checker_imports_nothing_from_the_analyses():
    """A fresh interpreter: importing the checker loads no other module of the package and no
    third-party package besides sympy (and its mpmath) and python-flint."""
    code = ("import sys\nbase = set(sys.modules)\nimport windrower_verify.certcheck\n"
            "new = set(sys.modules) - base\n"
            "print(sorted(m for m in new if m.startswith('windrower_verify')))\n"
            "print(sorted({m.split('.')[0] for m in new} - set(sys.stdlib_module_names)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()
    # the package's face and its version string, nothing else of the suite
    assert out[0] == "['windrower_verify', 'windrower_verify.certcheck', 'windrower_verify.version']"
    assert set(eval(out[1])) <= {"sympy", "mpmath", "flint", "windrower_verify", "_cython_3_2_8limitednofinalize",
                                 "cython_runtime", "_distutils_hack"}


@pytest.fixture(scope="module")
def doc(shipped_results):
    """The shipped document as the file holds it (through JSON)."""
    return json.loads(json.dumps(shipped_results, default=str))


def test_shipped_document_certificates_all_hold(doc, tmp_path, capsys):
    verdicts = certcheck.check_document(doc)
    kinds = {v.kind for v in verdicts}
    assert kinds == {"gain_interval", "lyapunov", "robust_interval", "circle_positive", "robust_box", "cascade_schur"}
    assert all(v.ok for v in verdicts), [v for v in verdicts if not v.ok]
    checks = {v.check for v in verdicts}
    for e in catalogue.entries(gated=True):
        assert f"stability.{e.check_id}" in checks, e.name
    assert "switched.certificate" in checks
    for name in ("velocity.with_delay", "velocity", "current", "cylinder.branch1.1B"):
        assert f"robust_stability.{name}" in checks
    # every lifted cascade's Schur certificate (cascade.linear) is re-checked too
    for comb in doc["cascade"]["linear"]["combinations"]:
        assert f"stability.cascade.{comb}" in checks
    # the filtered loop's robust bound is numerical: it carries no certificate
    assert "robust_stability.current.with_filter" not in checks
    f = tmp_path / "results.json"
    f.write_text(json.dumps(doc))
    assert main(["certify", str(f)]) == 0
    assert "certificates hold" in capsys.readouterr().out


def _first(doc, check):
    for path, c in certcheck.certificates(doc):
        if c.get("check") == check:
            return c
    raise KeyError(check)


def _bump_digit(text: str) -> str:
    """The text with its first non-zero digit changed (1 -> 2, ..., 9 -> 8)."""
    for i, ch in enumerate(text):
        if ch in "123456789":
            return text[:i] + ("8" if ch == "9" else str(int(ch) + 1)) + text[i + 1:]
    raise ValueError(text)


@pytest.mark.parametrize("check, field", [
    ("stability.cylinder.branch1.1A", ("upper", 0)),          # the enclosure of an exact rational bound
    ("stability.velocity.with_delay", ("upper", 0)),          # a certified ball's enclosure (raised past the bound)
    ("stability.current", ("den", 0)),                         # a coefficient of the polynomial
    ("stability.current.with_filter", ("zoh", "num_s", 0)),   # the ZOH recipe
    ("stability.velocity", ("sample",)),                       # the Schur-Cohn point
    ("switched.certificate", ("P_exact", 0, 0)),               # the LMI's rational P
    ("robust_stability.velocity.with_delay", ("upper", 0)),   # a robust enclosure
    ("robust_stability.current", ("families", 0, "a2", 0)),    # the curve's polynomial (the PI zero)
    ("robust_stability.cylinder.branch1.1B", ("scale_upper",)),  # the vertex's exact factor
    ("robust_stability.velocity", ("upper",)),                 # the branch and bound's window end
    ("robust_stability.velocity", ("declared", 0, "rel")),     # the box the pieces must cover
    ("stability.cascade.branch1.1A", ("char_poly", 11)),       # a ball coefficient of the lifted cascade
])
def test_one_changed_digit_fails_and_is_named(doc, tmp_path, capsys, check, field):
    """A changed number that breaks the proof fails, named by its check.  (The checker decides
    validity: a change that leaves a valid proof, e.g. a widened enclosure, or one delay piece
    whose cusp plant the neighbouring piece also holds, is accepted.)"""
    bad = copy.deepcopy(doc)
    node = _first(bad, check)
    *head, last = field
    for k in head:
        node = node[k]
    if check == "stability.velocity" and field == ("sample",):
        node[last] = "1000"               # a gain far outside the interval
    else:
        node[last] = _bump_digit(str(node[last]))
    if check != "stability.current":
        # the checker on the tampered certificate alone (cheap); the command on the whole copy once
        verdict, = certcheck.check_document({"certificate": _first(bad, check)})
        assert not verdict.ok and verdict.check == check
        return
    f = tmp_path / "tampered.json"
    f.write_text(json.dumps(bad))
    assert main(["certify", str(f)]) == 1
    out = capsys.readouterr().out
    assert "FAILS" in out and check in out.split("failing:")[-1]


def test_lyapunov_checker_rejects_an_indefinite_difference():
    """A 1x1 mode a = 2 with P = 1: P - a'Pa = -3 < 0 (and a marginal mode a = 1 holds)."""
    cert = {"kind": "lyapunov", "check": "x", "P_exact": [["1"]], "modes": {"m": [["2"]], "one": [["1"]]},
            "stable": ["m"], "marginal": ["one"]}
    v, = certcheck.check_document({"certificate": cert})
    assert not v.ok and "mode m" in v.detail
    cert["stable"] = []
    v, = certcheck.check_document({"certificate": cert})
    assert v.ok


def test_textbook_interval_certificate():
    """Ogata's ZOH 1/(s(s+1)) at T = 1 s (tests/textbook.py, [Oga] Ch. 4; DESIGN.md): stable
    for 0 < K < (1 - e^-1)/(1 - 2 e^-1) = 2.3922; its certificate holds, one with the upper
    enclosure moved to 2.5 does not."""
    a = textbook.OGATA_TYPE1_A
    cert = {"kind": "gain_interval", "check": "ogata", "den": [a, f"-1 - {a}", "1"],
            "num": [f"1 - 2*{a}", a], "lower": ["0", "0"],
            "upper": ["2.39221119", "2.39221120"], "sample": "1", "gain": "1", "contains": True}
    assert float(cert["upper"][0]) < textbook.OGATA_TYPE1_K_MAX < float(cert["upper"][1])
    v, = certcheck.check_document({"certificate": cert})
    assert v.ok, v.detail
    cert["upper"] = ["2.5", "2.5"]
    v, = certcheck.check_document({"certificate": cert})
    assert not v.ok


@pytest.mark.parametrize("content", ["{not json", "", "\xff"])
def test_unreadable_file_exits_2(tmp_path, capsys, content):
    f = tmp_path / "bad.json"
    f.write_bytes(content.encode("latin-1"))
    assert main(["certify", str(f)]) == 2
    assert "error:" in capsys.readouterr().err
    assert main(["certify", str(tmp_path / "missing.json")]) == 2


def test_a_document_without_certificates_fails(tmp_path, capsys):
    f = tmp_path / "empty.json"
    f.write_text("{}")
    assert main(["certify", str(f)]) == 1


def test_expression_grammar_refuses_code():
    with pytest.raises(certcheck.CertificateError):
        certcheck.parse("__import__('os')")
    with pytest.raises(certcheck.CertificateError):
        certcheck.parse("2**10000")


def test_valve_regions_are_proved_only_with_a_certificate_the_checker_accepts(shipped_results):
    """The valve regions' verdicts (Sec. 2.5, Fig. 10: exact Jury intervals and a sympy Lyapunov
    argument) carry no certificate that ``certify`` re-checks, so the sign-off lists them as
    evidence, not as proved; a document whose checker held ``regions.NAME`` would list it as proved."""
    from windrower_verify.report import signoff
    regions = sorted(n for n, r in shipped_results["regions"].items() if r.get("verdict"))
    assert regions
    proved, numeric = signoff._proved(shipped_results)
    assert not any(i["what"].startswith("valve region") for i in proved)
    assert {i["what"].split(":")[0] for i in numeric if i["what"].startswith("valve region")} == \
        {f"valve region {n}" for n in regions}
    doc = copy.deepcopy(shipped_results)
    doc["certification"]["holds"] = list(doc["certification"]["holds"]) + [f"regions.{regions[0]}"]
    proved, _ = signoff._proved(doc)
    assert [i["what"].split(":")[0] for i in proved if i["what"].startswith("valve region")] == \
        [f"valve region {regions[0]}"]


def test_results_carry_what_the_checker_accepts_and_signoff_reads_it(shipped_results):
    """results["certification"] is the checker's verdict on the document's certificates; the
    sign-off's proved list follows it: a loop whose certificate is not accepted moves to the
    numerical list."""
    cert = shipped_results["certification"]
    assert cert["fails"] == [] and "stability.current" in cert["holds"]
    assert {"circle_criterion.velocity", "circle_criterion.velocity.with_delay"} <= set(cert["holds"])
    from windrower_verify.report import signoff
    so = signoff.sign_off(shipped_results)
    proved, numeric = so["proved"], so["numeric"]
    assert any(i["what"].startswith("current: stable") for i in proved)
    assert any("circle criterion" in i["what"] for i in proved)
    doc = copy.deepcopy(shipped_results)
    doc["certification"]["holds"] = [c for c in cert["holds"] if c not in ("stability.current",
                                                                            "circle_criterion.velocity")]
    so = signoff.sign_off(doc)
    proved, numeric = so["proved"], so["numeric"]
    assert not any(i["what"].startswith("current: stable") for i in proved)
    assert any(i["what"].startswith("current: stable") for i in numeric)
    assert not any("(delay none)" in i["what"] for i in proved)
    # the lifted cascade and the velocity loop's branch and bound: proved exactly when accepted
    assert any(i["what"].startswith("the lifted linear cascade (branch1.1A)") for i in signoff._proved(shipped_results)[0])
    assert any(i["what"].startswith("velocity: robustly stable") for i in signoff._proved(shipped_results)[0])
    doc["certification"]["holds"] = [c for c in cert["holds"] if c not in ("stability.cascade.branch1.1A",
                                                                            "robust_stability.velocity")]
    proved, numeric = signoff._proved(doc)
    assert not any(i["what"].startswith(("the lifted linear cascade (branch1.1A)", "velocity: robustly"))
                   for i in proved)
    assert any(i["what"].startswith("the lifted linear cascade (branch1.1A)") for i in numeric)
