"""Waivers: known deviations of a design accepted by the policy file, each within a limit.

A policy file (``gate --policy FILE``; by default the shipped ``spec/policy.toml``) may
hold ``[[waiver]]`` entries::

    [[waiver]]
    check = "spec.current.with_filter.damping"   # a gate check id
    limit = 0.3747                               # the value a change may not worsen
    reason = "why the deviation is accepted"

A failing check named by a waiver is shown as ``waived`` with its figure, the limit and the
reason, as long as its figure is no worse than the limit (the check's own sense: a damping
or a margin may not fall below it, a settling time, an overshoot or an amplitude may not
rise above it); once a change makes it worse, the check fails and says so.  A waiver can
only come from a policy file: a gain file or ``--set`` that names one is refused.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable, Mapping

from ..config import ConfigError
from .records import FAIL, PASS, WAIVED, Check, fmt

WAIVER_TABLE = "waiver"
WAIVER_KEYS = ("check", "limit", "reason")

#: The sense of a check's figure where the check does not carry one: "min" (the figure must
#: not fall below the limit) or "max" (must not rise above it), by the id's first match.
SENSES = ((r"^(robust_)?(gain|phase)_margin\.", "min"), (r"\.damping$", "min"),
          (r"\.(settling_time|overshoot|steady_state_error|tracking)$", "max"),
          (r"^spec\.cascade\.limit_cycle\.", "max"))


def shipped_policy_path() -> Path:
    """The shipped policy: the waivers of the shipped design's hardware deviations."""
    return Path(__file__).resolve().parent.parent / "spec" / "policy.toml"


@dataclass(frozen=True)
class Waiver:
    check: str
    limit: float
    reason: str
    source: str
    line: int | None = None

    def to_dict(self) -> dict:
        return {"check": self.check, "limit": self.limit, "reason": self.reason, "source": self.source,
                "line": self.line}


def waivers_from(doc: Mapping, text: str, source: str) -> tuple[Waiver, ...]:
    """The ``[[waiver]]`` entries of a parsed policy document (``doc``, its ``text`` for the
    lines), or :class:`ConfigError` naming the file, line and key."""
    raw = doc.get(WAIVER_TABLE, [])
    starts = [n for n, ln in enumerate(text.splitlines(), 1) if re.match(r"\s*\[\[\s*waiver\s*\]\]", ln)]
    if not isinstance(raw, list) or not all(isinstance(w, Mapping) for w in raw):
        raise ConfigError("expected [[waiver]] tables (an array of tables with check, limit, reason)",
                          file=source, line=starts[0] if starts else None, key=WAIVER_TABLE)
    out, seen = [], {}
    for i, w in enumerate(raw):
        line = starts[i] if i < len(starts) else None
        key = f"{WAIVER_TABLE}[{i + 1}]"
        extra = sorted(set(w) - set(WAIVER_KEYS))
        if extra:
            raise ConfigError(f"unknown key {extra[0]!r}: a waiver has {', '.join(WAIVER_KEYS)}", file=source,
                              line=line, key=f"{key}.{extra[0]}")
        for k in WAIVER_KEYS:
            if k not in w:
                raise ConfigError(f"missing '{k}': a waiver has {', '.join(WAIVER_KEYS)}", file=source, line=line,
                                  key=f"{key}.{k}")
        check, limit, reason = w["check"], w["limit"], w["reason"]
        if not isinstance(check, str) or not re.fullmatch(r"[A-Za-z0-9_.\-]+", check):
            raise ConfigError(f"expected a gate check id (e.g. \"spec.current.with_filter.damping\"), found "
                              f"{check!r}", file=source, line=line, key=f"{key}.check")
        if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not math.isfinite(float(limit)):
            raise ConfigError(f"expected a finite number (the value a change may not worsen), found {limit!r}",
                              file=source, line=line, key=f"{key}.limit")
        if not isinstance(reason, str) or not reason.strip():
            raise ConfigError("expected a non-empty reason (why the deviation is accepted)", file=source, line=line,
                              key=f"{key}.reason")
        if check in seen:
            raise ConfigError(f"check {check!r} is waived twice (first at line {seen[check]})", file=source,
                              line=line, key=f"{key}.check")
        seen[check] = line
        out.append(Waiver(check, float(limit), reason.strip(), source, line))
    return tuple(out)


def load_waivers(path: str | Path | None = None) -> tuple[Waiver, ...]:
    """The waivers of a policy file (default: the shipped policy)."""
    from ..config.loader import load_policy_document
    doc, text, source = load_policy_document(path if path is not None else shipped_policy_path())
    return waivers_from(doc, text, source if path is not None else SHIPPED_POLICY_NAME)


#: How the shipped policy is named in messages (not its path on this machine).
SHIPPED_POLICY_NAME = "the shipped policy (windrower_verify/spec/policy.toml)"


def sense_of(c: Check) -> str | None:
    if c.sense in ("min", "max"):
        return c.sense
    for pattern, sense in SENSES:
        if re.search(pattern, c.id):
            return sense
    return None


def _num(x) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def apply_waivers(checks: Iterable[Check], waivers: Iterable[Waiver]) -> list[Check]:
    """The checks with the waivers applied: a failing check within its waiver's limit is
    ``waived``; one worse than the limit fails and says by how much; a waiver that names no
    check of this run is a failing ``waiver.CHECK`` (a stale policy)."""
    checks = list(checks)
    by_id = {c.id: i for i, c in enumerate(checks)}
    extra = []
    for w in waivers:
        where = f"{w.source}" + (f":{w.line}" if w.line else "")
        wd = {"limit": w.limit, "reason": w.reason, "source": where}
        i = by_id.get(w.check)
        if i is None:
            extra.append(Check(f"waiver.{w.check}", FAIL, f"the policy ({where}) waives {w.check}, which is not a "
                               "check of this gate run: remove the waiver or correct its check id", None, w.limit))
            continue
        c = checks[i]
        if c.status != FAIL:
            if c.status == PASS:
                checks[i] = replace(c, detail=c.detail + f" (waiver not needed: limit {fmt(w.limit)}, {where})",
                                    waiver=wd)
            continue
        v, sense = _num(c.value), sense_of(c)
        if v is None or sense is None:
            checks[i] = replace(c, detail=c.detail + f"; the policy's waiver ({where}) cannot apply: the check has no "
                                "figure to hold to its limit", waiver=wd)
            continue
        within = v >= w.limit if sense == "min" else v <= w.limit
        word = "at least" if sense == "min" else "at most"
        if within:
            checks[i] = replace(c, status=WAIVED, detail=c.detail + f"; waived: {fmt(v)} is {word} the waiver's limit "
                                f"{fmt(w.limit)} ({where}): {w.reason}", waiver=wd, sense=sense)
        else:
            checks[i] = replace(c, detail=c.detail + f"; worse than the waiver's limit {fmt(w.limit)} ({where}) by "
                                f"{fmt(abs(v - w.limit))}: the accepted deviation ({w.reason}) may not grow",
                                waiver=wd, sense=sense)
    return checks + extra
