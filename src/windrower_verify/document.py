"""The results document as frozen records.

:class:`Results` (the document; its loops as :class:`LoopRecord`), :class:`CheckRecord`
and :class:`GateReport` (the gate's verdict).  The records are frozen, print as readable
text, render as HTML in a notebook (``_repr_html_``) and give back the document they were
read from (``to_dict``), member for member.  Pure data: this module imports nothing of the
suite, so that every layer (the gate, the report, the API) can read records.
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterable, Mapping

__all__ = ["LoopRecord", "Results", "CheckRecord", "GateReport", "loop_records"]


def _frozen(obj: Any) -> Any:
    """A read-only deep view of a JSON value: mappings as MappingProxyType, lists as tuples."""
    if isinstance(obj, Mapping):
        return MappingProxyType({k: _frozen(v) for k, v in obj.items()})
    if isinstance(obj, (list, tuple)):
        return tuple(_frozen(v) for v in obj)
    return obj


def _thawed(obj: Any) -> Any:
    """The JSON value of a :func:`_frozen` view (dicts and lists again)."""
    if isinstance(obj, Mapping):
        return {k: _thawed(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return [_thawed(v) for v in obj]
    return obj


def _complex(pair) -> complex:
    return complex(pair[0] or 0.0, pair[1] or 0.0) if pair is not None else complex("nan")


def _fmt(x: Any, digits: int = 4) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


class _DocumentMembers:
    """Every member of the record's ``document`` is also an attribute (after the fields)."""

    def _owner(self) -> str:  # e.g. "loop 'current'", for the error message
        return type(self).__name__

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name in ("document", "loops"):
            raise AttributeError(name)
        try:
            return self.document[name]
        except KeyError:
            raise AttributeError(f"{self._owner()} has no member {name!r}") from None


# --------------------------------------------------------------------------- loops

@dataclass(frozen=True, repr=False)
class LoopRecord(_DocumentMembers):
    """One loop object of the results document.

    The contract's fields are attributes (``gain_interval`` as a tuple, ``poles`` as complex
    numbers); every other member of the loop object is an attribute too, read from
    :attr:`document`.

    Attributes
    ----------
    name : str
        The catalogue name, e.g. ``"cylinder.branch1"`` or ``"velocity.with_delay"``.
    gain_key : str
        The configuration key of the loop's scalar gain.
    gain : float
        Its configured value.
    gain_interval : tuple
        ``(lower, upper)`` of the stable gains, all else as configured (``None``: unbounded);
        ``()`` when no gain is stable.
    poles : tuple of complex
        Closed-loop poles at the configured gain.
    damping_ratio, settling_time_5pct : float or None
        Of the dominant pole pair.
    stable : bool
        At the configured gain.
    document : Mapping
        The loop object as the document holds it (read-only).
    """

    name: str
    gain_key: str
    gain: float
    gain_interval: tuple
    poles: tuple
    damping_ratio: float | None
    settling_time_5pct: float | None
    stable: bool
    document: Mapping = field(compare=False)

    @classmethod
    def from_dict(cls, d: Mapping, name: str | None = None) -> "LoopRecord":
        """The record of a loop object (``name`` defaults to the object's own)."""
        gi = d.get("gain_interval") or []
        return cls(name=name or str(d.get("name", "")), gain_key=str(d.get("gain_key", "")),
                   gain=d.get("gain"), gain_interval=tuple(gi),
                   poles=tuple(_complex(p) for p in d.get("poles") or ()),
                   damping_ratio=d.get("damping_ratio"), settling_time_5pct=d.get("settling_time_5pct"),
                   stable=bool(d.get("stable")), document=_frozen(dict(d)))

    def to_dict(self) -> dict:
        """The loop object, as read."""
        return _thawed(self.document)

    def _owner(self) -> str:
        return f"loop {self.name!r}"

    def __repr__(self) -> str:
        gi = self.gain_interval
        interval = "no stable gain" if not gi else f"{_fmt(gi[0])} < {self.gain_key.split('.')[-1]} < {_fmt(gi[1])}"
        return (f"LoopRecord({self.name}: {self.gain_key} = {_fmt(self.gain)}, stable for {interval}, "
                f"{'stable' if self.stable else 'UNSTABLE'}, zeta {_fmt(self.damping_ratio, 3)}, "
                f"5% settling {_fmt(self.settling_time_5pct, 3)} s)")

    def _repr_html_(self) -> str:
        return _table(["loop", "gain", "stable interval", "stable", "damping", "5% settling (s)"], [_row(self)])


def _row(L: LoopRecord) -> list[str]:
    gi = L.gain_interval
    return [L.name, f"{L.gain_key} = {_fmt(L.gain)}", "empty" if not gi else f"({_fmt(gi[0])}, {_fmt(gi[1])})",
            "yes" if L.stable else "NO", _fmt(L.damping_ratio, 3), _fmt(L.settling_time_5pct, 3)]


def _table(head: list[str], rows: Iterable[list[str]]) -> str:
    h = "".join(f"<th>{html.escape(x)}</th>" for x in head)
    b = "".join("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{b}</tbody></table>"


def loop_records(loops: Mapping) -> dict[str, LoopRecord]:
    """Every loop object of a ``loops`` section by catalogue name: ``current``,
    ``current.with_filter``, ``cylinder.branch1`` (its worst region), ``cylinder.branch1.1A``,
    ``velocity``, ``velocity.with_delay``, and the other readings (``variants``) as
    ``NAME.VARIANT``."""
    out: dict[str, LoopRecord] = {}

    def add(name: str, obj: Mapping) -> None:
        if not isinstance(obj, Mapping) or "gain_interval" not in obj:
            return
        out[name] = LoopRecord.from_dict(obj, name)
        for v, sub in sorted((obj.get("variants") or {}).items()):
            add(f"{name}.{v}", sub)
        for region, sub in sorted((obj.get("regions") or {}).items()):
            add(f"{name}.{region}", sub)

    for family, obj in sorted(loops.items()):
        if not isinstance(obj, Mapping):
            continue
        if family == "cylinder":
            for n, b in sorted((obj.get("branches") or {}).items()):
                add(f"cylinder.branch{n}", b)
            continue
        add(family, obj)
        for k, sub in sorted(obj.items()):  # e.g. velocity.with_delay, a loop object inside its family
            if k not in ("variants", "regions", "robust", "saturation") and isinstance(sub, Mapping):
                add(f"{family}.{k}", sub)
    return out


# --------------------------------------------------------------------------- results

@dataclass(frozen=True, repr=False)
class Results(_DocumentMembers):
    """A results document (schema_version 1) as a record.

    ``loops`` maps catalogue names to :class:`LoopRecord`; every top-level section of the
    document (``claims``, ``regions``, ``lmi``, ``validation``, ``versions``, ...) is an
    attribute holding it read-only.  ``to_dict()`` gives the document back, member for
    member, and ``Results.from_dict(r.to_dict()) == r``.
    """

    document: Mapping = field(compare=True)
    loops: Mapping = field(compare=False)

    @classmethod
    def from_dict(cls, doc: Mapping) -> "Results":
        """The record of a results document."""
        if not isinstance(doc, Mapping) or "loops" not in doc:
            raise ValueError("not a results document: it has no 'loops' section")
        return cls(document=_frozen(dict(doc)), loops=MappingProxyType(loop_records(doc["loops"])))

    def to_dict(self) -> dict:
        """The results document (a new, mutable copy)."""
        return _thawed(self.document)

    def _owner(self) -> str:
        return "the results document"

    def __repr__(self) -> str:
        lines = [f"Results(config {str(self.document.get('config_hash', ''))[:12]}, "
                 f"{len(self.loops)} loops, {len(self.document.get('claims') or ())} claims)"]
        lines += [f"  {L!r}" for L in self.loops.values() if "robust" in L.document]  # the gated loops
        lmi = self.document.get("lmi") or {}
        if lmi:
            lines.append(f"  switched-system LMI: {lmi.get('status')}, certificate verified: "
                         f"{lmi.get('certificate_verified')}")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        rows = [_row(L) for L in self.loops.values()]
        lmi = self.document.get("lmi") or {}
        return (f"<p>windrower_verify results, configuration {html.escape(str(self.document.get('config_hash', ''))[:12])}"
                f"; switched-system LMI: {html.escape(str(lmi.get('status')))}</p>"
                + _table(["loop", "gain", "stable interval", "stable", "damping", "5% settling (s)"], rows))


# --------------------------------------------------------------------------- gate

@dataclass(frozen=True, repr=False)
class CheckRecord(_DocumentMembers):
    """One gate check: ``id``, ``status`` (pass, fail, inconclusive, info), ``detail`` and
    the other members of the gate's JSON as attributes."""

    id: str
    status: str
    detail: str
    document: Mapping = field(compare=False)

    @classmethod
    def from_dict(cls, d: Mapping) -> "CheckRecord":
        return cls(str(d["id"]), str(d["status"]), str(d.get("detail", "")), _frozen(dict(d)))

    def to_dict(self) -> dict:
        return _thawed(self.document)

    @property
    def passed(self) -> bool:
        return self.status == "pass"

    def _owner(self) -> str:
        return f"check {self.id!r}"

    def __repr__(self) -> str:
        return f"{self.status.upper():12s} {self.id}: {self.detail}"


@dataclass(frozen=True, repr=False)
class GateReport:
    """The gate's verdict over a :class:`Results`: ``passed``, ``exit_code`` (0 or 1, as the
    ``gate`` command), ``checks`` and ``failing``."""

    checks: tuple
    exit_code: int
    results: Results = field(compare=False)

    @property
    def passed(self) -> bool:
        return self.exit_code == 0

    @property
    def failing(self) -> tuple:
        return tuple(c for c in self.checks if c.status in ("fail", "inconclusive"))

    def to_dict(self) -> dict:
        return {"passed": self.passed, "exit_code": self.exit_code, "checks": [c.to_dict() for c in self.checks]}

    def __repr__(self) -> str:
        head = f"GateReport({'PASS' if self.passed else 'FAIL'}: {len(self.checks)} checks, {len(self.failing)} failing)"
        return "\n".join([head] + [f"  {c!r}" for c in self.failing])

    def _repr_html_(self) -> str:
        rows = [[c.status, c.id, c.detail] for c in self.checks]
        return (f"<p>gate: <b>{'passes' if self.passed else 'fails'}</b> ({len(self.failing)} failing of "
                f"{len(self.checks)})</p>" + _table(["status", "check", "detail"], rows))
