"""The shipped configuration files (``paper.toml`` first, then every other shipped
``*.toml``) merged into one document, and the one flattener of configurations.

The lowest module of the configuration: it imports neither the loader nor the domain
declaration, both of which read the shipped design from here.
"""

from __future__ import annotations

import copy
import json
import tomllib
from functools import lru_cache
from importlib import resources
from typing import Any, Mapping

PAPER_FILE = "paper.toml"
ASSUMPTIONS_TABLE = "assumptions"

__all__ = ["PAPER_FILE", "ASSUMPTIONS_TABLE", "paper_document", "paper_defaults", "flatten", "shipped_flat"]


def _shipped_files() -> list:
    """paper.toml first, then every other shipped *.toml (e.g. plant.toml), sorted."""
    root = resources.files(__package__)
    names = sorted(p.name for p in root.iterdir() if p.name.endswith(".toml"))
    names.remove(PAPER_FILE)
    return [root.joinpath(n) for n in [PAPER_FILE] + names]


def _merge_new(into: dict, new: Mapping[str, Any], where: str) -> None:
    for k, v in new.items():
        if k in into and isinstance(into[k], dict) and isinstance(v, Mapping):
            _merge_new(into[k], v, f"{where}.{k}")
        elif k in into:
            raise RuntimeError(f"shipped configuration defines {where}.{k} twice")
        else:
            into[k] = copy.deepcopy(v)


@lru_cache(maxsize=1)
def _paper_document_cached() -> str:
    doc: dict = {}
    for f in _shipped_files():
        _merge_new(doc, tomllib.loads(f.read_text(encoding="utf-8")), f.name)
    return json.dumps(doc)


def paper_document() -> dict:
    """The shipped files merged, the assumptions table included.

    Returns
    -------
    dict
        A fresh copy each call (the files are parsed once per process).
    """
    return json.loads(_paper_document_cached())


def paper_defaults() -> dict:
    """The shipped design, without the assumptions table.

    Returns
    -------
    dict
        A fresh nested dict.
    """
    doc = paper_document()
    doc.pop(ASSUMPTIONS_TABLE, None)
    return doc


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested mapping as dotted keys: the one flattener of configurations.

    Parameters
    ----------
    d : Mapping
        A nested mapping (a configuration).
    prefix : str
        Put before every key, with a dot.

    Returns
    -------
    dict
        ``{"dotted.key": value}``.
    """
    out = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, Mapping):
            out.update(flatten(v, key))
        else:
            out[key] = v
    return out


def shipped_flat() -> dict[str, Any]:
    """The shipped design flattened.

    Returns
    -------
    dict
        Every configuration key -> its shipped value.
    """
    return flatten(paper_defaults())
