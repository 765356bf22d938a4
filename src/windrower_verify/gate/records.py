"""The gate's records (a check, the gate's result) and the number formats of its messages."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

PASS, FAIL, INCONCLUSIVE, INFO, WAIVED = "pass", "fail", "inconclusive", "info", "waived"
STATUSES = (PASS, FAIL, INCONCLUSIVE, INFO, WAIVED)
#: Statuses that do not fail the gate: reported (INFO) or a known deviation accepted by the
#: policy within its limit (WAIVED).
NOT_GATED = (INFO, WAIVED)


# --------------------------------------------------------------------------- records

@dataclass(frozen=True)
class Check:
    """One gate check.  Also readable as a mapping: ``check["id"]``."""

    id: str
    status: str                  # "pass" | "fail" | "inconclusive" | "info" (reported, not gated)
    detail: str
    value: Any = None
    limit: Any = None
    key: str | None = None       # config key to blame
    line: int | None = None      # its line in the user's file, when known
    derived_from: str | None = None  # the check whose failure this one follows from
    sense: str | None = None     # "min": value must be >= limit; "max": <= limit (a figure a waiver can bound)
    admissible: Mapping | None = None  # {"key", "interval", "method"}: where the failing gain passes
    waiver: Mapping | None = None      # {"limit", "reason", "source"}: the policy's waiver applied

    @property
    def passed(self) -> bool:
        return self.status == PASS

    def __getitem__(self, name: str) -> Any:
        return self.to_dict()[name]

    def to_dict(self) -> dict:
        d = {"id": self.id, "passed": self.passed, "status": self.status, "detail": self.detail,
                "value": _jsonable(self.value), "limit": _jsonable(self.limit), "key": self.key,
                "line": self.line, "derived_from": self.derived_from}
        if self.admissible is not None:
            d["admissible"] = {"key": self.admissible["key"], "interval": [_jsonable(x) for x in
                                                                           self.admissible["interval"]],
                               "method": self.admissible["method"]}
        if self.waiver is not None:
            d["waiver"] = {k: _jsonable(v) for k, v in self.waiver.items()}
        return d


@dataclass(frozen=True)
class GateResult:
    checks: tuple
    config_path: str | None = None
    config_hash: str | None = None
    results: Mapping | None = field(default=None, compare=False, repr=False)

    @property
    def passed(self) -> bool:
        gated = [c for c in self.checks if c.status not in NOT_GATED]
        return bool(gated) and all(c.passed for c in gated)

    @property
    def exit_code(self) -> int:
        return 0 if self.passed else 1

    def counts(self) -> dict:
        n = {st: 0 for st in STATUSES}
        for c in self.checks:
            n[c.status] += 1
        return {"tests": len(self.checks), "passed": n[PASS], "failures": n[FAIL],
                "inconclusive": n[INCONCLUSIVE], "info": n[INFO], "waived": n[WAIVED]}

    def failing(self) -> list:
        return [c for c in self.checks if not c.passed and c.status not in NOT_GATED]

    def to_list(self) -> list:
        return [c.to_dict() for c in self.checks]

    def results_with_checks(self) -> dict:
        doc = dict(self.results or {})
        doc["checks"] = self.to_list()
        return doc


# --------------------------------------------------------------------------- formatting

def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, tuple):
        return [_jsonable(x) for x in v]
    return v


def fmt(x: Any) -> str:
    """A number for a message: 2 decimals from 1 up, 4 significant digits below."""
    if x is None:
        return "n/a"
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return str(x)
    x = float(x)
    if not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    if x == 0:
        return "0"
    if abs(x) >= 1e5 or abs(x) < 1e-3:
        return f"{x:.4g}"
    if abs(x) >= 1:
        return f"{x:.2f}"
    return f"{x:.4g}"


def _val(x: Any) -> str:
    """A configured value as the user wrote it (9.4, 60, 0.15)."""
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x) if isinstance(x, float) else str(x)


def admissible_text(adm) -> str:
    """``passes for KEY in (LO, HI)`` of an ``admissible`` record, with its method; an empty
    interval says no value of the key passes with the other keys fixed."""
    itv = list(adm.get("interval") or [])
    key, method = adm.get("key"), adm.get("method")
    if len(itv) != 2:
        return f"no value of {key} passes every gated check with the other keys fixed ({method})"
    lo, hi = itv
    return (f"passes for {key} in ({'-inf' if lo is None else fmt(lo)}, {'inf' if hi is None else fmt(hi)})"
            f" ({method})")


def _interval_text(lo, hi, sym: str) -> str:
    if lo is None and hi is None:
        return f"every {sym}"
    if lo is None:
        return f"{sym} < {fmt(hi)}"
    if hi is None:
        return f"{fmt(lo)} < {sym}"
    return f"{fmt(lo)} < {sym} < {fmt(hi)}"


