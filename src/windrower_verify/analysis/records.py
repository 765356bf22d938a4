"""A frozen record that is also a read-only mapping of its whole section.

The analyses' larger sections (the switched-system certificate, the valve regions) carry
dozens of keys.  Their records name the fields consumers read as attributes and keep the
whole JSON-ready section in ``detail``, readable as a mapping (``r["status"]``).
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Mapping


class SectionRecord(Mapping):
    """Mixin for a frozen dataclass with a ``detail: Mapping`` field (a MappingProxyType)."""

    detail: Mapping

    def __getitem__(self, key: str):
        return self.detail[key]

    def __iter__(self):
        return iter(self.detail)

    def __len__(self) -> int:
        return len(self.detail)

    def to_dict(self) -> dict:
        return dict(self.detail)

    def __reduce__(self):
        """Pickled with ``detail`` as a dict (a MappingProxyType cannot be pickled: the step
        cache, :mod:`windrower_verify.cache`, could not keep a section holding one)."""
        import dataclasses
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.init}
        values["detail"] = dict(self.detail)
        return (_rebuilt, (type(self), values))


def _rebuilt(cls, values: dict):
    values = dict(values)
    values["detail"] = MappingProxyType(values["detail"])
    return cls(**values)
