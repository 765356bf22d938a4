"""The results document as frozen records.

:class:`Results` (the document; its loops as :class:`LoopRecord`), :class:`CheckRecord`
and :class:`GateReport` (the gate's verdict).  The records are frozen, print as readable
text, render as HTML in a notebook (``_repr_html_``) and give back the document they were
read from (``to_dict``), member for member.  Pure data: this module imports nothing of the
suite, so that every layer (the gate, the report, the API) can read records.
"""

from __future__ import annotations

import html
from collections import abc
import json
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterable, Mapping

__all__ = ["LoopRecord", "Results", "CheckRecord", "GateReport", "loop_records", "SCHEMA_VERSION", "SECTIONS",
           "HEADER", "section_record", "ClaimRecord", "ClaimsSection", "ValidationRecord", "ValidationSection",
           "ChecksSection", "LoopsSection", "LmiSection", "RegionsSection", "CascadeSection", "RobustnessSection",
           "FalsificationSection", "CertificationSection", "FigureDataSection", "MappingSection"]


#: The leaf types of a JSON value: an array of only these is copied whole (the figure data
#: hold some 10^5 numbers; an isinstance check per number would cost a second).
_SCALARS = frozenset((int, float, str, bool, type(None)))


def _frozen(obj: Any) -> Any:
    """A read-only deep view of a JSON value: mappings as MappingProxyType, lists as tuples."""
    tp = type(obj)
    if tp in _SCALARS:
        return obj
    if tp is list or tp is tuple:
        if all(type(v) in _SCALARS for v in obj):   # a flat array: one copy
            return tuple(obj)
        return tuple([_frozen(v) for v in obj])
    if isinstance(obj, abc.Mapping):
        return MappingProxyType({k: _frozen(v) for k, v in obj.items()})
    if isinstance(obj, (list, tuple)):
        return tuple([_frozen(v) for v in obj])
    return obj


def _thawed(obj: Any) -> Any:
    """The JSON value of a :func:`_frozen` view (dicts and lists again)."""
    tp = type(obj)
    if tp in _SCALARS:
        return obj
    if tp is tuple:
        if all(type(v) in _SCALARS for v in obj):
            return list(obj)
        return [_thawed(v) for v in obj]
    if isinstance(obj, abc.Mapping):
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
        doc = self.__dict__.get("document")
        if not isinstance(doc, Mapping) or name not in doc:
            raise AttributeError(f"{self._owner()} has no member {name!r}")
        return doc[name]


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
    """Every loop object of a ``loops`` section by catalogue name.

    ``current``, ``current.with_filter``, ``cylinder.branch1`` (its worst region),
    ``cylinder.branch1.1A``, ``velocity``, ``velocity.with_delay``, and the other readings
    (``variants``) as ``NAME.VARIANT``.

    Parameters
    ----------
    loops : Mapping
        The results document's ``loops``.

    Returns
    -------
    dict of str to LoopRecord
        The records by name.
    """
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

    def section(self, name: str):
        """The frozen record of a section (:data:`SECTIONS`, :func:`section_record`)."""
        if name not in self.document:
            raise KeyError(f"the results document has no section {name!r}")
        return section_record(name, _thawed(self.document[name]))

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


# --------------------------------------------------------------------------- sections

#: The version of the results document's layout (``schema_version``); defined once, here.
SCHEMA_VERSION = 1


class _Section(_DocumentMembers):
    """A section of the results document as a frozen record: its typed members as fields,
    every member also as an attribute, ``document`` the section as read (read-only).

    ``from_dict(d).to_dict() == d`` and ``from_dict(r.to_dict()) == r`` for every JSON value
    ``d`` the document holds in the section."""

    #: The document member (``section``) this record reads.
    section = ""

    @classmethod
    def _typed(cls, d: Any) -> dict:
        return {}

    @classmethod
    def from_dict(cls, d: Any):
        """The record of the section's JSON value ``d``."""
        return cls(**cls._typed(d), document=_frozen(d))

    def to_dict(self) -> Any:
        """The section's JSON value (a new, mutable copy)."""
        return _thawed(self.document)

    def _owner(self) -> str:
        return f"section {self.section!r}"

    def __repr__(self) -> str:
        n = len(self.document) if isinstance(self.document, (Mapping, tuple)) else 1
        return f"{type(self).__name__}({self.section}: {n} members)"


def _get(d: Any, key: str, default: Any = None) -> Any:
    return d.get(key, default) if isinstance(d, Mapping) else default


@dataclass(frozen=True, repr=False)
class ClaimRecord(_Section):
    """One claim of the paper's ledger: ``id``, ``verdict``, ``kind`` and ``note``."""

    section = "claims[]"
    id: str
    verdict: str
    kind: str | None
    note: str | None
    document: Mapping = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {"id": str(_get(d, "id", "")), "verdict": str(_get(d, "verdict", "")), "kind": _get(d, "kind"),
                "note": _get(d, "note")}

    def __repr__(self) -> str:
        return f"{self.verdict:32s} {self.id}"


@dataclass(frozen=True, repr=False)
class ClaimsSection(_Section):
    """``claims``: the ledger of the paper's claims, one :class:`ClaimRecord` each."""

    section = "claims"
    claims: tuple
    document: tuple = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {"claims": tuple(ClaimRecord.from_dict(c) for c in d or ())}


@dataclass(frozen=True, repr=False)
class ValidationRecord(_Section):
    """One comparison of an analysis with the reference implementation: ``id``, ``agrees``,
    ``gating``."""

    section = "validation[]"
    id: str
    agrees: bool | None
    gating: bool | None
    document: Mapping = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {"id": str(_get(d, "id", "")), "agrees": _get(d, "agrees"), "gating": _get(d, "gating")}


@dataclass(frozen=True, repr=False)
class ValidationSection(_Section):
    """``validation``: the analyses against the reference implementation."""

    section = "validation"
    entries: tuple
    document: tuple = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {"entries": tuple(ValidationRecord.from_dict(v) for v in d or ())}


@dataclass(frozen=True, repr=False)
class ChecksSection(_Section):
    """``checks``: the gate's checks written into the document, one :class:`CheckRecord` each."""

    section = "checks"
    checks: tuple
    document: tuple = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {"checks": tuple(CheckRecord.from_dict(c) for c in d or ())}


@dataclass(frozen=True, repr=False)
class LoopsSection(_Section):
    """``loops``: every loop object by catalogue name (:func:`loop_records`)."""

    section = "loops"
    loops: Mapping
    document: Mapping = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {"loops": MappingProxyType(loop_records(d or {}))}


@dataclass(frozen=True, repr=False)
class LmiSection(_Section):
    """``lmi``: the switched-system certificate: ``status``, ``certificate_verified``,
    ``decay_rate``, ``dwell_time``, ``margin``."""

    section = "lmi"
    status: str | None
    certificate_verified: bool | None
    decay_rate: Any
    dwell_time: Any
    margin: Any
    document: Mapping = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {k: _frozen(_get(d, k)) for k in ("status", "certificate_verified", "decay_rate", "dwell_time", "margin")}


@dataclass(frozen=True, repr=False)
class RegionsSection(_Section):
    """``regions``: the valve regions (1A ... 3B), each with its ``verdict``."""

    section = "regions"
    verdicts: Mapping
    document: Mapping = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {"verdicts": MappingProxyType({k: _get(v, "verdict") for k, v in (d or {}).items()})}


@dataclass(frozen=True, repr=False)
class CascadeSection(_Section):
    """``cascade``: the reference cascade's runs (``velocity_step``, ``cylinder_steps``,
    ``oscillation``) and the lifted linear cascade (``linear``)."""

    section = "cascade"
    velocity_step: Mapping | None
    cylinder_steps: Mapping | None
    oscillation: Mapping | None
    linear: Mapping | None
    document: Mapping = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {k: _frozen(_get(d, k)) for k in ("velocity_step", "cylinder_steps", "oscillation", "linear")}


@dataclass(frozen=True, repr=False)
class RobustnessSection(_Section):
    """``robustness``: the Monte-Carlo campaign: ``seed``, ``runs``, ``fraction_meeting``,
    ``specs`` (limit, sense and source of each)."""

    section = "robustness"
    seed: int | None
    runs: int | None
    fraction_meeting: Any
    specs: Mapping | None
    document: Mapping = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {k: _frozen(_get(d, k)) for k in ("seed", "runs", "fraction_meeting", "specs")}


@dataclass(frozen=True, repr=False)
class FalsificationSection(_Section):
    """``falsification``: each requirement's search, by id, with ``falsified``."""

    section = "falsification"
    falsified: Mapping
    document: Mapping = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {"falsified": MappingProxyType({k: _get(v, "falsified") for k, v in (d or {}).items()})}


@dataclass(frozen=True, repr=False)
class CertificationSection(_Section):
    """``certification``: the certificates re-checked by ``checker``: ``holds`` and ``fails``."""

    section = "certification"
    checker: str | None
    holds: tuple
    fails: tuple
    document: Mapping = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {"checker": _get(d, "checker"), "holds": _frozen(_get(d, "holds") or ()),
                "fails": _frozen(_get(d, "fails") or ())}


@dataclass(frozen=True, repr=False)
class FigureDataSection(_Section):
    """``figure_data``: what the report draws: ``rlocus``, ``step``, ``sweep``, ``scenarios``."""

    section = "figure_data"
    rlocus: Mapping | None
    step: Mapping | None
    sweep: Mapping | None
    scenarios: Mapping | None
    document: Mapping = field(compare=True)

    @classmethod
    def _typed(cls, d):
        return {k: _frozen(_get(d, k)) for k in ("rlocus", "step", "sweep", "scenarios")}


@dataclass(frozen=True, repr=False)
class MappingSection(_Section):
    """A section that is a mapping of names to values: ``config`` (the configuration the
    document was computed from), ``assumptions`` (key -> the reasoning behind a value the paper
    does not print), ``versions`` (package -> version, ``git_commit``), ``admissible``."""

    name: str
    document: Mapping = field(compare=True)

    @classmethod
    def from_dict(cls, d: Any, name: str = ""):
        """The record of a mapping section's JSON value ``d`` (``name``: the section)."""
        return cls(name=name, document=_frozen(d))

    def _owner(self) -> str:
        return f"section {self.name!r}"

    def __repr__(self) -> str:
        return f"MappingSection({self.name}: {len(self.document)} members)"


#: Every top-level member of the results document: its record type (a section) or the
#: Python type of a header value.
SECTIONS: dict[str, type] = {
    "loops": LoopsSection, "claims": ClaimsSection, "validation": ValidationSection, "checks": ChecksSection,
    "lmi": LmiSection, "regions": RegionsSection, "cascade": CascadeSection, "robustness": RobustnessSection,
    "falsification": FalsificationSection, "certification": CertificationSection,
    "figure_data": FigureDataSection, "config": MappingSection, "assumptions": MappingSection,
    "versions": MappingSection, "admissible": MappingSection,
}
#: The header members: plain values.
HEADER: dict[str, type] = {"schema_version": int, "config_hash": str, "scope": str}


def section_record(name: str, value: Any):
    """The frozen record of the results document's section ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`SECTIONS`.
    value : JSON value
        The section as the document holds it.

    Returns
    -------
    record
        ``SECTIONS[name].from_dict(value)``; ``to_dict()`` gives ``value`` back.

    Raises
    ------
    KeyError
        When the document has no section of that name.
    """
    cls = SECTIONS[name]
    return cls.from_dict(value, name) if cls is MappingSection else cls.from_dict(value)
