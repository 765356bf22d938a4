"""The command line: analyze / claims / rlocus through main([...])."""

import json

from windrower_verify.cli import main


def test_analyze_json_is_deterministic_and_complete(tmp_path, capsys, shipped_results):
    """Two builds of the same inputs give the same bytes: the command's document against the
    session's (built earlier in this process by results.build_results); ``--no-cache``: a fresh
    build against the fixture's, which filled the session's step cache."""
    from windrower_verify.results import dumps
    a = tmp_path / "a.json"
    assert main(["analyze", "--no-cache", "--json", str(a)]) == 0
    cap = capsys.readouterr()
    out = cap.out
    # stderr is not a terminal here: timestamped stage lines, so a CI log never looks hung
    import re
    stages = re.findall(r"^\[\d\d:\d\d:\d\d\] analyze: (.+)$", cap.err, re.M)
    assert len(stages) >= 5 and "claims ledger" in stages, cap.err
    assert "Claims ledger" in out and "current" in out
    assert a.read_text() == dumps(shipped_results)
    doc = json.loads(a.read_text())
    assert doc["schema_version"] == 1
    for key in ("current", "velocity"):
        loop = doc["loops"][key]
        for k in ("gain_interval", "gain_interval_exact", "poles", "damping_ratio", "settling_time_5pct", "stable"):
            assert k in loop, (key, k)
    assert set(doc["loops"]["cylinder"]["branches"]) == {"1", "2", "3", "4"}
    assert "with_delay" in doc["loops"]["velocity"]
    assert list(doc) == sorted(doc)
    assert len(doc["claims"]) == 28


def test_set_changes_results(tmp_path):
    """``--set`` reaches the results document (through the gate's document, which the same
    loader builds as analyze's; analyze's own path is the test above)."""
    f = tmp_path / "r.json"
    assert main(["gate", "--set", "current.kpi=60", "--json", str(f)]) == 1
    doc = json.loads(f.read_text())
    assert doc["loops"]["current"]["stable"] is False
    assert doc["loops"]["current"]["gain"] == 60
    assert doc["config"]["current"]["kpi"] == 60


def test_claims_table(capsys):
    assert main(["claims"]) == 0
    out = capsys.readouterr().out
    assert "CYL-EQ5" in out and "discrepancy" in out and "verdicts:" in out


def test_rlocus_writes_figure(tmp_path, capsys):
    out = tmp_path / "cyl.svg"
    assert main(["rlocus", "cylinder", "--branch", "3", "--out", str(out)]) == 0
    assert out.exists() and "cylinder.branch3.B" in capsys.readouterr().out


def test_rlocus_bad_usage(tmp_path, capsys):
    assert main(["rlocus", "cylinder", "--branch", "2", "--region", "B", "--out", str(tmp_path / "x.png")]) == 2
    assert "drives region(s) 1A" in capsys.readouterr().err
    assert main(["rlocus", "current", "--out", str(tmp_path / "x.jpg")]) == 2
    assert "ending in .svg or .png or .pdf" in capsys.readouterr().err
    assert main(["rlocus", "current", "--out", str(tmp_path / "x.pdf")]) == 0   # issue 25: .pdf was refused
    assert (tmp_path / "x.pdf").read_bytes()[:5] == b"%PDF-"
    assert main(["rlocus", "nonsense", "--out", "x.png"]) == 2
    assert main([]) == 2
