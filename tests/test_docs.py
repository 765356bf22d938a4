"""The documentation (docs/, Sphinx): the generated reference pages cover every
configuration key and every family of gate checks, and every command has a how-to page.

Building the site (``sphinx-build -W -b html docs OUT``) is CI's job (.ci/run); these tests
read the generated text through :mod:`windrower_verify.reference` without Sphinx.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from windrower_verify import reference

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(scope="module")
def config_page():
    return reference.config_reference()


def test_config_reference_has_every_key_with_its_domain_and_assumptions(config_page):
    from windrower_verify.config import assumptions, known_keys
    from windrower_verify.config.domains import DOMAINS

    for key in known_keys():
        assert f"   * - ``{key}``" in config_page, key
    assert len(re.findall(r"^   \* - ``", config_page, re.M)) == len(known_keys())   # each key once
    assert f"{len(assumptions())} of the {len(known_keys())} values are *assumptions*" in config_page
    assert config_page.count("assumption: ") == len(assumptions())
    assert DOMAINS["current.kpi"].describe() in config_page


def test_check_reference_covers_every_check_of_the_shipped_gate(shipped_checked):
    ids = [c["id"] for c in shipped_checked["checks"]]
    assert ids and reference.undocumented_checks(ids) == []
    families = {i.split(".", 1)[0] for i in ids}
    page = reference.check_reference()
    for f in families:
        assert f"   * - ``{f}``" in page, f
    # every falsification requirement (the gate's falsify.REQ ids) and every claim
    # (read through the public loaders, not the reference module's own readers)
    from windrower_verify.claims.vocabulary import load_claims
    from windrower_verify.falsify import load_requirements
    reqs, claims = [r.id for r in load_requirements()], [c.id for c in load_claims()]
    assert reqs and claims
    for req in reqs:
        assert f"``{req}``" in page, req
    for claim in claims:
        assert f"``{claim}``" in page, claim


def test_an_undocumented_check_is_found():
    assert reference.undocumented_checks(["stability.current", "newfamily.x", "stability.nowhere",
                                          "spec.current.wobble", "falsify.NO-SUCH-REQ"]) == [
        "newfamily.x", "stability.nowhere", "spec.current.wobble", "falsify.NO-SUCH-REQ"]


def test_every_command_has_a_how_to_page_with_its_help():
    pages = {p.stem for p in (DOCS / "howto").glob("*.rst")} - {"index"}
    assert pages == set(reference.commands())
    for cmd in reference.commands():
        text = (DOCS / "howto" / f"{cmd}.rst").read_text(encoding="utf-8")
        assert f".. windrower-help:: {cmd}" in text and f"windrower-verify {cmd}" in text, cmd
        assert reference.command_help(cmd).startswith(f"usage: windrower-verify {cmd}")
    with pytest.raises(KeyError, match="no command 'nope'"):
        reference.command_help("nope")


def test_sphinx_sources_hold_the_pages_the_issue_asks_for():
    conf = (DOCS / "conf.py").read_text(encoding="utf-8")
    assert "wv_reference" in conf and (DOCS / "_ext" / "wv_reference.py").exists()
    index = (DOCS / "index.rst").read_text(encoding="utf-8")
    for page in ("tutorial", "howto/index", "reference/config", "reference/checks", "theory", "api"):
        assert f"   {page}\n" in index and (DOCS / f"{page}.rst").exists(), page
    assert ".. windrower-reference:: config" in (DOCS / "reference" / "config.rst").read_text()
    assert ".. windrower-reference:: checks" in (DOCS / "reference" / "checks.rst").read_text()
    tutorial = (DOCS / "tutorial.rst").read_text(encoding="utf-8")
    assert "windrower-verify gate gains.toml" in tutorial and "velocity.kp" in tutorial


def test_reference_command_line(capsys):
    assert reference.main(["checks"]) == 0 and "Check families" in capsys.readouterr().out
    assert reference.main(["nope"]) == 2 and "usage:" in capsys.readouterr().err


def test_readme_is_short_and_every_link_into_the_docs_resolves():
    """Issue 25: the README shrinks to what a newcomer needs first and links to the docs;
    each link names a page that exists (and the index lists it, so Sphinx builds it)."""
    root = DOCS.parent
    readme = (root / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\((docs/[^)#]+)\)", readme)
    assert {"docs/tutorial.rst", "docs/reference/config.rst", "docs/reference/checks.rst", "docs/theory.rst",
            "docs/howto/index.rst"} <= set(links), links
    index = (DOCS / "index.rst").read_text(encoding="utf-8")
    for link in links:
        assert (root / link).is_file(), link
        page = link[len("docs/"):-len(".rst")]
        assert page == "index" or f"   {page}\n" in index or page.startswith("howto/"), page
    assert len(readme.splitlines()) < 200, len(readme.splitlines())
