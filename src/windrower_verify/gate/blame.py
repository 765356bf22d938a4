"""Which configuration key a failing check blames, and its line in the user's file.

The candidates of a loop come from the catalogue (:mod:`windrower_verify.catalogue`): its
gain key first, then the keys it depends on.  The blamed key is the first candidate the
configuration changes from the shipped design, else the first candidate.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from .. import catalogue
from ..config import Params
from ..config.loader import key_lines
from ..config.shipped import flatten, paper_defaults



class Blame:
    """Chooses the config key to blame: the first candidate the configuration changes
    from the shipped design, else the first candidate; and its line in the user's file."""

    def __init__(self, params: Params | None, config_path: str | None):
        self.changed: set = set()
        if params is not None:
            shipped = flatten(paper_defaults())
            mine = flatten(params.to_dict())
            self.changed = {k for k, v in mine.items() if shipped.get(k) != v}
        self.lines: dict = {}
        if config_path is not None:
            try:
                self.lines = key_lines(Path(config_path).read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError):
                self.lines = {}
        self.params = params
        self.config_path = config_path

    def pick(self, candidates: Sequence[str]) -> tuple[str | None, int | None]:
        cands = [c for c in candidates if c]
        if not cands:
            return None, None
        for c in cands:
            if c in self.changed:
                return c, self.lines.get(c)
        return cands[0], self.lines.get(cands[0])

    def value(self, key: str):
        if self.params is None:
            return None
        try:
            return self.params.get_path(key)
        except (KeyError, TypeError):
            return None


def loop_candidates(check_id: str) -> list:
    """The config keys a gated loop depends on, gain first (from the catalogue)."""
    base = check_id
    for suffix in (".robust",):
        base = base.removesuffix(suffix)
    try:
        return list(catalogue.by_check_id(base).keys)
    except KeyError:
        return []


def cylinder_candidates() -> list:
    """The keys of the switched cylinder loop (its certificate)."""
    return list(catalogue.cylinder_keys())
