"""The results document as frozen records (windrower_verify.document): every section
round-trips exactly through from_dict/to_dict (issue 20, "Records in")."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from windrower_verify import document as D
from windrower_verify import results as results_module
from windrower_verify import results_schema


#: Sections a fresh ``analyze`` does not write: ``report --falsification`` attaches the search.
OPTIONAL = {"falsification"}
COMMITTED = Path(__file__).resolve().parents[1] / "reports" / "results.json"


@pytest.fixture(scope="module")
def doc(shipped_checked):
    """The shipped results document as written (``results.dumps``) and read back, with the
    committed report's falsification section (the search is not rerun here)."""
    d = json.loads(results_module.dumps(shipped_checked))
    committed = json.loads(COMMITTED.read_text(encoding="utf-8"))
    for k in OPTIONAL:
        d.setdefault(k, committed[k])
    return d


def test_every_member_of_the_document_has_a_record(shipped_checked, doc):
    assert set(shipped_checked) | OPTIONAL == set(D.SECTIONS) | set(D.HEADER)
    assert set(doc) == set(D.SECTIONS) | set(D.HEADER)
    for k, tp in D.HEADER.items():
        assert isinstance(doc[k], tp), k


@pytest.mark.parametrize("name", sorted(D.SECTIONS))
def test_section_round_trips_exactly(doc, name):
    value = doc[name]
    rec = D.section_record(name, value)
    assert isinstance(rec, D.SECTIONS[name])
    back = rec.to_dict()
    assert back == value
    assert json.dumps(back, sort_keys=True) == json.dumps(value, sort_keys=True)  # same types, same float bits
    assert D.section_record(name, back) == rec
    first = dataclasses.fields(rec)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(rec, first, None)


def test_typed_members_read_the_section(doc):
    claims = D.section_record("claims", doc["claims"])
    assert [c.id for c in claims.claims] == [c["id"] for c in doc["claims"]]
    assert {c.verdict for c in claims.claims} <= {"reproduced", "reproduced-with-interpretation", "discrepancy",
                                                  "not-checkable"}
    checks = D.section_record("checks", doc["checks"])
    assert [c.status for c in checks.checks] == [c["status"] for c in doc["checks"]]
    lmi = D.section_record("lmi", doc["lmi"])
    assert (lmi.status, lmi.certificate_verified) == (doc["lmi"]["status"], doc["lmi"]["certificate_verified"])
    assert lmi.per_group == D.section_record("lmi", doc["lmi"]).per_group      # members as attributes
    loops = D.section_record("loops", doc["loops"])
    assert loops.loops["current"].gain_interval == tuple(doc["loops"]["current"]["gain_interval"])
    fals = D.section_record("falsification", doc["falsification"])
    assert dict(fals.falsified) == {k: v["falsified"] for k, v in doc["falsification"].items()}
    with pytest.raises(AttributeError, match="no member"):
        lmi.no_such_member  # noqa: B018


def test_results_give_each_section_and_the_schema_version_is_defined_once(doc):
    r = D.Results.from_dict(doc)
    assert r.section("regions") == D.section_record("regions", doc["regions"])
    with pytest.raises(KeyError):
        r.section("nothing")
    assert results_module.SCHEMA_VERSION is D.SCHEMA_VERSION is results_schema.SCHEMA_VERSION
    assert doc["schema_version"] == D.SCHEMA_VERSION
