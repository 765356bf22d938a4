"""numpydoc docstrings on every public name of the package's faces: the Python API and its
records, the spec limits, the layers, the shipped configuration and the figures (numpydoc's
"Parameters" and "Returns" sections; https://numpydoc.readthedocs.io/en/latest/format.html)."""

from __future__ import annotations

import importlib
import inspect
import re

import pytest

#: The modules whose every public name (``__all__``) carries a numpydoc docstring.
MODULES = ("windrower_verify.api", "windrower_verify.document", "windrower_verify.specs",
           "windrower_verify.layers", "windrower_verify.config.shipped", "windrower_verify.figures.style",
           "windrower_verify.figures.rootlocus", "windrower_verify.figures.sweep",
           "windrower_verify.figures.montecarlo", "windrower_verify.figures.scenarios",
           "windrower_verify.figures.falsify", "windrower_verify.figures.step")


def numpydoc_problems(name: str, obj) -> list[str]:
    """What a public function's or class's docstring lacks (empty when nothing)."""
    doc = inspect.getdoc(obj)
    if not doc or len(doc.split()) < 4:
        return [f"{name}: no docstring"]
    if not inspect.isfunction(obj):
        return []
    out = []
    sig = inspect.signature(obj)
    params = [p for p in sig.parameters if p not in ("self", "cls")]
    if params:
        if "Parameters\n----------" not in doc:
            out.append(f"{name}: no Parameters section")
        section = doc.split("Parameters\n----------", 1)[-1].split("\n\n", 1)[0] if "Parameters" in doc else ""
        section = re.split(r"\n\w[\w ]*\n-{3,}", doc.split("Parameters\n----------", 1)[-1])[0] if section else ""
        for p in params:   # a line "p : type" (or "a, p : type") of the section
            if not re.search(rf"^(?:\**\w+, )*\**{re.escape(p)}(?:, \**\w+)*\s*(?::|$)", section, re.M):
                out.append(f"{name}: parameter {p!r} undocumented")
    ret = sig.return_annotation
    if ret not in (None, "None", inspect.Signature.empty) and "Returns\n-------" not in doc:
        out.append(f"{name}: no Returns section")
    return out


def test_the_checker_finds_a_missing_section():
    def f(a, b) -> int:
        """Adds two numbers together.

        Parameters
        ----------
        a : int
            The first.
        """
    assert numpydoc_problems("f", f) == ["f: parameter 'b' undocumented", "f: no Returns section"]


@pytest.mark.parametrize("module", MODULES)
def test_public_names_have_numpydoc_docstrings(module):
    mod = importlib.import_module(module)
    names = getattr(mod, "__all__", None)
    assert names, f"{module} declares no __all__"
    problems = [p for n in names for p in numpydoc_problems(f"{module}.{n}", getattr(mod, n))
                if inspect.isfunction(getattr(mod, n)) or inspect.isclass(getattr(mod, n))]
    assert not problems, "\n".join(problems)
