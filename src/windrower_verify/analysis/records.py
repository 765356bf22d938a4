"""A frozen record that is also a read-only mapping of its whole section.

The analyses' larger sections (the switched-system certificate, the valve regions) carry
dozens of keys.  Their records name the fields consumers read as attributes and keep the
whole JSON-ready section in ``detail``, readable as a mapping (``r["status"]``).
"""

from __future__ import annotations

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
