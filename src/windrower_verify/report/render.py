"""Render the report from the results document (and figure files) with Jinja2.

Nothing here computes a result: every number on the page is read from the results
document and only formatted (significant digits, units, ordering).  The figures are
drawn beforehand by :func:`collect_figures` with the analyses' own plotting functions;
:func:`write_report` only inlines and copies them.

Determinism: the templates iterate in sorted or document order, SVGs are written with a
fixed hash salt and without dates, their ``<metadata>`` block is dropped and their ids
are made unique per figure, and no date appears unless ``SOURCE_DATE_EPOCH`` is set.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import re
import sys
import textwrap
from pathlib import Path
from typing import Any, Mapping

__all__ = ["write_report", "cmd_report", "collect_figures", "FIGURE_SECTIONS"]

TEMPLATES = Path(__file__).resolve().parent / "templates"

#: Sections of the report, in the paper's order (id, title).
FIGURE_SECTIONS = ("current", "cylinder", "velocity", "validation", "other")

#: The appendices after the sign-off, in their order (anchor, title): their letters, the
#: contents and the headings all follow from this one list.
APPENDICES = (
    ("details", "Sign-off details"),
    ("current", "Current loop (Sec. 2.3, Fig. 5)"),
    ("cylinder", "Cylinder position loop (Secs. 2.4–2.5)"),
    ("switched", "Switched-system certificate"),
    ("velocity", "Velocity loop (Sec. 2.6, Eq. 14)"),
    ("validation", "The reference implementation: validation, campaign, falsification, cascade"),
    ("claims", "Claims ledger"),
    ("gate", "Gate checks"),
    ("assumptions", "Assumptions"),
    ("sensitivity", "Assumption sensitivity"),
    ("config", "Configuration"),
    ("versions", "Tool and library versions"),
)

#: Printed page sizes (``report --paper``): the CSS ``@page`` size of each; A4 by default.
PAPER_SIZES = {"a4": "A4", "letter": "letter"}
DEFAULT_PAPER = "a4"


def appendices() -> list[dict]:
    """The appendices with their letters (A, B, ...) and headings ("Appendix A. ...")."""
    return [{"id": a, "letter": chr(ord("A") + i), "title": t, "heading": f"Appendix {chr(ord('A') + i)}. {t}"}
            for i, (a, t) in enumerate(APPENDICES)]


_IDENT = re.compile(r"(?<![\w-])-{0,2}[A-Za-z0-9]+(?:[._/:-][A-Za-z0-9]+)+|(?<![\w-])--[A-Za-z][\w-]*")


def _ident_html(token: str) -> str:
    """One identifier (escaped) with break opportunities after its dots, underscores and
    slashes only: each part that holds a hyphen kept on one line (a browser would break after
    a hyphen), never a break inside a word."""
    parts = [p for p in re.split(r"(?<=[._/])", token) if p]
    return "<wbr>".join(f'<span class="nb">{p}</span>' if "-" in p else p for p in parts)


def ids(text: Any):
    """``text`` escaped for HTML, each identifier in it (a check id, a config key, a claim
    id, a command-line option: a word with dots, underscores, hyphens or slashes and at least
    two letters) breakable only at its dots, underscores and slashes (``<wbr>``), its
    hyphenated parts kept whole."""
    from markupsafe import Markup, escape
    esc = str(escape("" if text is None else text))

    def one(m):
        tok = m.group(0)
        return _ident_html(tok) if sum(ch.isalpha() for ch in tok) >= 2 else tok
    return Markup(_IDENT.sub(one, esc))


def ident(text: Any):
    """An identifier in ``<code>`` (:func:`ids`)."""
    from markupsafe import Markup
    return Markup(f'<code class="id">{ids(text)}</code>')

from ..claims.vocabulary import RANK as _VERDICT_ORDER  # the one order of verdicts, worst first
from ..catalogue import gain_symbol
from .signoff import anchor, sign_off


# --------------------------------------------------------------------------- formatting

def num(x: Any, digits: int = 4) -> str:
    """A reported number with ``digits`` significant digits; None -> an em dash."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if not isinstance(x, (int, float)):
        return str(x)
    x = float(x)
    if not math.isfinite(x):
        return "∞" if x > 0 else ("−∞" if x < 0 else "nan")
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def pct(x: Any, digits: int = 3) -> str:
    if x is None or isinstance(x, bool) or not isinstance(x, (int, float)):
        return "—"
    return f"{100 * float(x):.{digits}g} %"


def pole_text(p) -> str:
    re_, im = (float(p[0]), float(p[1]))
    if im == 0:
        return num(re_)
    return f"{num(re_)} {'+' if im > 0 else '−'} j{num(abs(im))}"


def poles_text(ps) -> str:
    """Closed-loop poles, conjugate pairs written once as a ± jb."""
    if not ps:
        return "—"
    items, used = [], set()
    for i, p in enumerate(ps):
        if i in used:
            continue
        re_, im = float(p[0]), float(p[1])
        if im != 0:
            for j in range(i + 1, len(ps)):
                if j not in used and abs(float(ps[j][0]) - re_) <= 1e-9 * max(1, abs(re_)) \
                        and abs(float(ps[j][1]) + im) <= 1e-9 * max(1, abs(im)):
                    used.add(j)
                    items.append(f"{num(re_)} ± j{num(abs(im))}")
                    break
            else:
                items.append(pole_text(p))
        else:
            items.append(num(re_))
        used.add(i)
    return ", ".join(items)


def interval_text(itv, gain_key: str | None) -> str:
    if isinstance(itv, (list, tuple)) and len(itv) == 0:
        return "empty: unstable at every gain"
    if not isinstance(itv, (list, tuple)) or len(itv) != 2:
        return "—"
    s = gain_symbol(gain_key)
    lo, hi = itv
    if lo is None and hi is None:
        return f"every {s}"
    if lo is None:
        return f"{s} < {num(hi, 6)}"
    if hi is None:
        return f"{num(lo, 6)} < {s}"
    return f"{num(lo, 6)} < {s} < {num(hi, 6)}"


def scalar_text(v: Any) -> str:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return num(v, 6)
    if isinstance(v, bool):
        return "yes" if v else "no"
    if v is None:
        return "—"
    if isinstance(v, Mapping):
        t = json.dumps(v, sort_keys=True, default=str, ensure_ascii=False)
        return t if len(t) <= 240 else _cut(t, 240) + f" … ({len(v)} entries in results.json)"
    if isinstance(v, (list, tuple)):
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v) and len(v) <= 8:
            return "[" + ", ".join(num(x, 6) for x in v) + "]"
        s = json.dumps(v, sort_keys=True, default=str, ensure_ascii=False)
        return s if len(s) <= 240 else _cut(s, 240) + f" … ({len(v)} entries in results.json)"
    return str(v)


def _cut(s: str, n: int) -> str:
    """``s`` cut before ``n`` characters at a word or list boundary (never inside a word or number)."""
    if len(s) <= n:
        return s
    i = max(s.rfind(sep, 0, n) for sep in (" ", ",", ";"))
    return s[:i if i > 0 else n].rstrip(" ,;")


def flat_scalars(d: Any, prefix: str = "", *, depth: int = 3, skip: tuple = ()) -> list[tuple[str, str]]:
    """(dotted key, text) of the scalars of a nested mapping, sorted; long lists summarised."""
    out: list = []
    if not isinstance(d, Mapping):
        return out
    for k in sorted(d, key=str):
        if k in skip:
            continue
        v = d[k]
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping):
            if depth > 1:
                out.extend(flat_scalars(v, key, depth=depth - 1, skip=skip))
            else:
                out.append((key, scalar_text(dict(v))))
        elif isinstance(v, (list, tuple)) and v and isinstance(v[0], Mapping) and len(v) <= 6:
            for i, x in enumerate(v):
                out.extend(flat_scalars(x, f"{key}[{i}]", depth=max(depth - 1, 1), skip=skip))
        elif isinstance(v, (list, tuple)) and v and isinstance(v[0], (Mapping, list, tuple)):
            out.append((key, scalar_text(list(v))))
        else:
            out.append((key, scalar_text(v)))
    return out


def side_by_side(d: Any, *, skip: tuple = ()) -> tuple[list[tuple[str, str]], list[dict]]:
    """A nested mapping as key/value rows plus side-by-side tables: each member that maps two
    or more names to mappings (``circle: {exact: {...}, none: {...}}``) becomes one table
    with a column per name and a row per field, instead of one row per name and field; the
    rest stays key/value rows (:func:`flat_scalars`)."""
    rows, tables = [], []
    if not isinstance(d, Mapping):
        return rows, tables
    for k in sorted(d, key=str):
        if k in skip:
            continue
        v = d[k]
        subs = {n: x for n, x in v.items() if isinstance(x, Mapping)} if isinstance(v, Mapping) else {}
        if len(subs) >= 2:
            cols = sorted(subs, key=str)
            flat = {n: dict(flat_scalars(subs[n], depth=2)) for n in cols}
            fields = sorted({f for n in cols for f in flat[n]})
            tables.append({"title": str(k), "columns": [str(c) for c in cols],
                           "rows": [(f, [flat[n].get(f, "—") for n in cols]) for f in fields]})
            rest = {n: x for n, x in v.items() if n not in subs}
            rows.extend(flat_scalars(rest, str(k), depth=2))
        else:
            rows.extend(flat_scalars({k: v}, depth=3))
    return rows, tables


def _md_cell(s: Any) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


# --------------------------------------------------------------------------- view model

_METRICS: tuple = (
    ("configured gain", lambda L: f"{L.get('gain_key', '')} = {num(L.get('gain'), 6)}"),
    ("stable gain interval", lambda L: interval_text(L.get("gain_interval"), L.get("gain_key"))),
    ("exact bounds", lambda L: _exact(L.get("gain_interval_exact"))),
    ("how the bounds were derived", lambda L: _methods(L.get("gain_interval_methods"))),
    ("robust interval (every plant of the declared uncertainty)",
     lambda L: interval_text((L.get("robust") or {}).get("gain_interval"), L.get("gain_key")) if L.get("robust") else "—"),
    ("robust bound reached at (worst case)", lambda L: _worst(L.get("robust"))),
    ("uncertainty box", lambda L: _box(L.get("robust"))),
    ("worst-case gain / phase margin", lambda L: _robust_margins(L.get("robust"))),
    ("closed-loop poles", lambda L: poles_text(L.get("poles"))),
    ("spectral radius", lambda L: num(L.get("spectral_radius"), 6)),
    ("damping ratio (dominant poles)", lambda L: num(L.get("damping_ratio"))),
    ("natural frequency, rad/s", lambda L: num(L.get("natural_frequency"))),
    ("5 % settling time (dominant poles), s", lambda L: num(L.get("settling_time_5pct"))),
    ("step: 5 % settling time, s", lambda L: num((L.get("step") or {}).get("settling_time_5pct"))),
    ("step: overshoot", lambda L: pct((L.get("step") or {}).get("overshoot"))),
    ("step: steady-state error", lambda L: num((L.get("step") or {}).get("steady_state_error"), 3)),
    ("gain margin", lambda L: _gm(L.get("margins") or {})),
    ("phase margin", lambda L: _pm(L.get("margins") or {})),
    ("sample time, s", lambda L: num(L.get("dt"))),
    ("stable", lambda L: "yes" if L.get("stable") is True else ("NO" if L.get("stable") is False else "—")),
)


def _methods(m) -> str:
    if not isinstance(m, (list, tuple)) or len(m) != 2:
        return "—"
    return f"lower: {m[0] or '—'}; upper: {m[1] or '—'}"


def _worst(rob) -> str:
    if not isinstance(rob, Mapping):
        return "—"
    w = rob.get("worst_case") or {}
    return ", ".join(f"{k} = {num(v, 6)}" for k, v in sorted(w.items())) or "the nominal plant (no declared uncertainty)"


def _box(rob) -> str:
    if not isinstance(rob, Mapping):
        return "—"
    b = rob.get("box") or {}
    return "; ".join(f"{k} in [{num(v[0], 6)}, {num(v[1], 6)}]" for k, v in sorted(b.items())) or "none declared"


def _robust_margins(rob) -> str:
    if not isinstance(rob, Mapping):
        return "—"
    m = rob.get("worst_case_margins") or {}
    gm = m.get("gain_margin_db")
    pm = m.get("phase_margin_deg")
    return f"{num(gm) + ' dB' if gm is not None else '—'} / {num(pm) + '°' if pm is not None else '—'}"


def _exact(ex) -> str:
    if not isinstance(ex, (list, tuple)) or len(ex) != 2:
        return "—"
    lo, hi = ex
    return f"lower: {lo if lo is not None else '—'}; upper: {hi if hi is not None else '—'}"


def _gm(m: Mapping) -> str:
    if m.get("gain_margin") is None and m.get("gain_margin_db") is None:
        return "∞ (no phase crossover)" if m else "—"
    return f"{num(m.get('gain_margin'))} ({num(m.get('gain_margin_db'))} dB) at {num(m.get('wpc'))} rad/s"


def _pm(m: Mapping) -> str:
    if m.get("phase_margin_deg") is None:
        return "∞ (no gain crossover)" if m else "—"
    return f"{num(m.get('phase_margin_deg'))}° at {num(m.get('wgc'))} rad/s"


def loop_table(columns: list[tuple[str, Mapping]]) -> dict:
    """A comparison table: one column per loop object, one row per reported metric."""
    cols = [(label, L) for label, L in columns if isinstance(L, Mapping)]
    rows = [(name, [f(L) for _, L in cols]) for name, f in _METRICS]
    return {"headers": [label for label, _ in cols], "rows": rows,
            "titles": [(label, L.get("title", "")) for label, L in cols]}


def _variants(L: Mapping, base: str) -> list[tuple[str, Mapping]]:
    v = L.get("variants") or {}
    return [(f"variant: {k}" + (f" ({base})" if base else ""), v[k]) for k in sorted(v) if isinstance(v[k], Mapping)]


def _claims(results: Mapping) -> list[dict]:
    claims = [c for c in results.get("claims") or [] if isinstance(c, Mapping)]
    indexed = list(enumerate(claims))
    indexed.sort(key=lambda ic: (_VERDICT_ORDER.get(ic[1].get("verdict"), -1), ic[0]))
    return [dict(c) for _, c in indexed]


def _claim_counts(claims: list) -> list[tuple[str, int]]:
    counts: dict = {}
    for c in claims:
        counts[c.get("verdict")] = counts.get(c.get("verdict"), 0) + 1
    return sorted(counts.items(), key=lambda kv: (_VERDICT_ORDER.get(kv[0], -1), str(kv[0])))


def _saturation(results: Mapping) -> Mapping | None:
    for cand in (results.get("saturation"), (results.get("loops") or {}).get("velocity", {}).get("saturation"),
                 results.get("velocity_saturation")):
        if isinstance(cand, Mapping) and cand:
            return cand
    return None


def _region_rows(results: Mapping) -> list[dict]:
    regions = results.get("regions") or {}
    out = []
    for name in ("1A", "1B", "2A", "2B", "3A", "3B"):
        r = regions.get(name)
        if isinstance(r, Mapping):
            out.append({"name": name, "verdict": r.get("verdict", "—"), "argument": r.get("argument", "")})
    for name in sorted(k for k in regions if k not in ("1A", "1B", "2A", "2B", "3A", "3B")):
        r = regions[name]
        if isinstance(r, Mapping):
            out.append({"name": name, "verdict": r.get("verdict", "—"), "argument": r.get("argument", "")})
    return out


_LMI_HEAD = ("status", "certificate_verified", "margin", "margin_definition", "decay_rate", "contraction",
             "states", "realisation", "transitions", "modes_before_merging")


def _matrix(rows, digits: int = 6) -> list[list[str]]:
    """A matrix's rows as text (floats to ``digits`` significant digits; exact entries as written)."""
    out = []
    for r in rows or []:
        if isinstance(r, (list, tuple)):
            out.append([num(x, digits) if isinstance(x, (int, float)) else str(x) for x in r])
    return out


def _lmi_view(results: Mapping) -> dict | None:
    """The switched-system section: the head figures, the certificate (P as floats and as
    exact rationals, each exact check with its least pivot), the modes, the realisations
    without a common P and their destabilising sequences."""
    lmi = results.get("lmi")
    if not isinstance(lmi, Mapping) or not lmi:
        return None
    head = [(k, scalar_text(lmi[k])) for k in _LMI_HEAD if k in lmi and not isinstance(lmi[k], Mapping)]
    modes = []
    for m in lmi.get("modes") or []:
        if isinstance(m, Mapping):
            modes.append({"name": m.get("name", ""), "kind": m.get("kind", ""), "branch": scalar_text(m.get("branch")),
                          "regions": ", ".join(str(x) for x in m.get("regions") or []),
                          "spectral_radius": num(m.get("spectral_radius"), 6), "A": _matrix(m.get("A"), 6)})
    cert = lmi.get("certificate") if isinstance(lmi.get("certificate"), Mapping) else {}
    ex = lmi.get("exact_check") if isinstance(lmi.get("exact_check"), Mapping) else {}
    checks = [{"what": i.get("what", ""), "ok": bool(i.get("ok")), "pivot": num(i.get("min_pivot"), 4),
               "kernel": i.get("kernel_exact")} for i in ex.get("items") or [] if isinstance(i, Mapping)]
    numeric = lmi.get("numeric_check") if isinstance(lmi.get("numeric_check"), Mapping) else {}
    variants = []
    for name, v in sorted((lmi.get("variants") or {}).items()):
        if isinstance(v, Mapping):
            seq = v.get("destabilising_sequence")
            variants.append({"name": name, "realisation": v.get("realisation", ""),
                             "status": v.get("joint_status", ""), "verified": bool(v.get("joint_certificate_verified")),
                             "reason": v.get("joint_reason") or "", "decided_by": v.get("joint_decided_by") or "",
                             "sequence": flat_scalars(seq, depth=2) if isinstance(seq, Mapping) else [],
                             "groups_verified": bool(v.get("all_groups_verified"))})
    seq = lmi.get("destabilising_sequence")
    dwell = lmi.get("dwell_time")
    groups = []
    for g, G in sorted((lmi.get("per_group") or {}).items()):
        if isinstance(G, Mapping):
            groups.append({"name": g, "status": G.get("status", ""), "verified": bool(G.get("certificate_verified")),
                           "margin": num(G.get("margin"), 4), "modes": len(G.get("modes") or [])})
    solver = lmi.get("solver") if isinstance(lmi.get("solver"), Mapping) else {}
    return {"head": head, "modes": modes, "groups": groups,
            "P": _matrix(cert.get("P"), 9), "P_exact": _matrix(cert.get("P_exact")),
            "rho2": cert.get("rho2_exact"), "checks": checks, "checks_ok": bool(ex.get("verified")),
            "numeric": flat_scalars(numeric, depth=1),
            "solver": [(k, scalar_text(solver[k])) for k in ("name", "status", "solves", "cvxpy", "clarabel", "scs")
                       if k in solver],
            "attempts": [", ".join(f"{k} {scalar_text(a[k])}" for k in sorted(a)) for a in solver.get("attempts") or []
                         if isinstance(a, Mapping)],
            "variants": variants,
            "sequence": flat_scalars(seq, depth=2) if isinstance(seq, Mapping) else [],
            "dwell": flat_scalars(dwell, depth=1) if isinstance(dwell, Mapping) else [],
            "simulation": flat_scalars(lmi.get("simulation"), depth=1) if isinstance(lmi.get("simulation"), Mapping)
            else []}


def _sensitivity_view(sec) -> dict | None:
    """The sensitivity table: per assumption its range and, for each flipped item, the
    values between which it flips (read from the ``sensitivity`` section)."""
    if not isinstance(sec, Mapping) or not sec.get("assumptions"):
        return None
    rows, quiet = [], []
    for a in sec["assumptions"]:
        if not isinstance(a, Mapping):
            continue
        tried = ", ".join(scalar_text(t.get("value")) for t in a.get("tried") or [] if isinstance(t, Mapping))
        limited = "; ".join(f"{x.get('end')}: {x.get('reason')}" for x in a.get("limited") or []
                            if isinstance(x, Mapping))
        flips = [f for f in a.get("flips") or [] if isinstance(f, Mapping)]
        if not flips:
            quiet.append({"key": a.get("key"), "nominal": scalar_text(a.get("nominal")), "stated": a.get("stated"),
                          "tried": tried, "limited": limited})
            continue
        for i, f in enumerate(flips):
            item = str(f.get("item", ""))
            kind, _, ident = item.partition(" ")
            rows.append({"key": a.get("key"), "first": i == 0, "span": len(flips),
                         "nominal": scalar_text(a.get("nominal")), "stated": a.get("stated"), "tried": tried,
                         "limited": limited, "item": item,
                         "href": "#" + anchor("claim" if kind == "claim" else "check", ident),
                         "change": f"{f.get('nominal')} → {f.get('flipped')}",
                         "at": scalar_text(f.get("at")), "holds_to": scalar_text(f.get("holds_to")),
                         "margin": (f"{100 * f['margin']:+.3g} %" if isinstance(f.get("margin"), (int, float)) else "—")})
    return {"rows": rows, "quiet": quiet, "evaluations": sec.get("evaluations"), "n_items": sec.get("items_decided"),
            "flipped": len(sec.get("items_flipped") or []), "stale": bool(sec.get("stale")),
            "relative": sec.get("relative"), "steps": sec.get("bisection_steps"),
            "skip": ", ".join(sec.get("skip_tables") or []), "config_hash": sec.get("config_hash")}


def _figure_section(name: str) -> str:
    kind, _, rest = name.partition(".")
    if kind == "sim":
        return "validation"
    for s in ("current", "cylinder", "velocity"):
        if rest.startswith(s):
            return s
    return "other"


_KIND_ORDER = {"rlocus": 0, "step": 1, "sweep": 2, "sim": 3}


_SVG_ATTR = re.compile(r'(\s(d|points|x|y|x1|x2|y1|y2|cx|cy|r|width|height|transform|viewBox)=")([^"]*)"')
_SVG_NUM = re.compile(r"-?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _fixed(x: float, digits: int) -> str:
    t = f"{x:.{digits}f}".rstrip("0").rstrip(".") if digits else f"{x:.0f}"
    t = "0" if t in ("-0", "") else t
    return t.replace("0.", ".", 1) if t.startswith("0.") else (t.replace("-0.", "-.", 1) if t.startswith("-0.") else t)


def _path_data(d: str) -> str:
    """A path's ``d`` with 0.1 pt resolution: a path of straight lines (M, L, Z) as its first
    point and relative steps in tenths (``l``), any other path rounded to 0.01 pt."""
    tokens = re.findall(r"[A-Za-z]|" + _SVG_NUM.pattern, d)
    if not tokens or set(t for t in tokens if t.isalpha()) - {"M", "L", "Z"}:
        return " ".join(_fixed(float(t), 2) if not t.isalpha() else t for t in tokens)
    out, i, cmd, cur, start, last = [], 0, "", None, None, ""
    while i < len(tokens):
        if tokens[i].isalpha():
            cmd, i = tokens[i], i + 1
            if cmd == "Z":
                out.append("z")
                cur, last = start, "z"
                continue
        elif cmd == "M":
            cmd = "L"  # the pairs after a moveto are linetos
        if cmd == "Z" or i + 1 >= len(tokens):
            break
        x, y = round(float(tokens[i]) * 10), round(float(tokens[i + 1]) * 10)
        i += 2
        if cmd == "M" or cur is None:
            out.append(f"M{_fixed(x / 10, 1)} {_fixed(y / 10, 1)}")
            start, last = (x, y), "M"
        else:
            dx, dy = _fixed((x - cur[0]) / 10, 1), _fixed((y - cur[1]) / 10, 1)
            step = dx + ("" if dy.startswith("-") else " ") + dy
            out.append(("l" if last != "l" else ("" if dx.startswith("-") else " ")) + step)
            last = "l"
        cur = (x, y)
    return "".join(out)


def _compact_svg(text: str) -> str:
    """The same drawing in fewer bytes: coordinates to 0.01 pt (paths of lines to 0.1 pt, as
    relative steps), no zero rotations, no ids nothing refers to, no attribute-less groups,
    no indentation.  At the report's display scale (at most about 2 px per pt) 0.1 pt is
    below a pixel's fifth."""
    def attr(m):
        name, val = m.group(2), m.group(3)
        if name == "d":
            return f'{m.group(1)}{_path_data(val)}"'
        return m.group(1) + re.sub(r"\s+", " ", _SVG_NUM.sub(lambda n: _fixed(float(n.group()), 2), val)).strip() + '"'
    text = _SVG_ATTR.sub(attr, text)
    text = re.sub(r'\s*transform="rotate\(-?0 [^")]*\)"', "", text)
    refs = set(re.findall(r'(?:href="#|url\(#)([^")]+)', text))
    text = re.sub(r'\sid="([^"]+)"', lambda m: m.group(0) if m.group(1) in refs else "", text)
    out, stack, pos = [], [], 0
    for m in re.finditer(r"<g(\s[^>]*)?>|</g>", text):
        out.append(text[pos:m.start()])
        pos = m.end()
        if m.group(0) == "</g>":
            if stack.pop():
                out.append("</g>")
        elif m.group(0).endswith("/>"):
            out.append(m.group(0))
        else:
            keep = bool((m.group(1) or "").strip())
            stack.append(keep)
            if keep:
                out.append(m.group(0))
    out.append(text[pos:])
    return re.sub(r"\n\s*", "\n", "".join(out))


def _normalise_svg(text: str, prefix: str) -> str:
    """Inline-ready SVG: no XML declaration, doctype or metadata; ids unique per figure."""
    text = re.sub(r"<\?xml[^>]*\?>\s*", "", text)
    text = re.sub(r"<!DOCTYPE[^>]*>\s*", "", text, flags=re.S)
    text = _compact_svg(re.sub(r"<metadata>.*?</metadata>\s*", "", text, flags=re.S))
    text = re.sub(r'(\bid="|href="#|url\(#)([^")]+)', lambda m: f"{m.group(1)}{prefix}-{m.group(2)}", text)
    return text.strip() + "\n"


def _file_svg(text: str) -> str:
    """The figures/ copy: the same drawing, compacted, without the date-bearing metadata block."""
    return _compact_svg(re.sub(r"<metadata>.*?</metadata>\s*", "", text, flags=re.S))


def _figures(figures: Mapping, fig_dir: Path) -> dict:
    out: dict = {s: [] for s in FIGURE_SECTIONS}
    seen: dict = {}
    for name in sorted(figures, key=lambda n: (_KIND_ORDER.get(n.split(".", 1)[0], 9), n)):
        spec = figures[name]
        if isinstance(spec, (str, Path)):
            spec = {"path": spec}
        spec = dict(spec)
        section = spec.get("section") or _figure_section(name)
        caption = spec.get("caption") or name
        if spec.get("absent") is not None or spec.get("path") is None:
            out.setdefault(section, []).append({"name": name, "caption": caption,
                                                "absent": spec.get("absent") or "not produced"})
            continue
        src = Path(spec["path"])
        safe = re.sub(r"[^A-Za-z0-9_.-]", "_", name)
        if src.suffix.lower() != ".svg":
            raise ValueError(f"figure {name!r}: the report inlines SVG only, got {src.name!r}")
        text = src.read_text(encoding="utf-8")
        dest = fig_dir / f"{safe}.svg"
        dest.write_text(_file_svg(text), encoding="utf-8")
        fid = "f" + re.sub(r"[^A-Za-z0-9]", "", safe)
        entry = {"name": name, "caption": caption, "file": f"figures/{safe}.svg", "kind": name.split(".", 1)[0],
                 "anchor": f"fig-{safe}"}
        if text in seen:  # the same drawing (e.g. two branches of one design): inlined once
            entry["same_as"] = seen[text]
        else:
            seen[text] = {"anchor": entry["anchor"], "caption": caption}
            entry["svg"] = _normalise_svg(text, fid)
        out.setdefault(section, []).append(entry)
    keep = {Path(f["file"]).name for sec in out.values() for f in sec if "file" in f}
    for old in fig_dir.glob("*.svg"):  # a figure of an earlier report that this one does not have
        # (only the report's own kinds: analyses/ scripts keep their figures in the same folder)
        if old.name not in keep and old.name.split(".", 1)[0] in _KIND_ORDER:
            old.unlink()
    return out


def _generated() -> str | None:
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if not epoch:
        return None
    try:
        t = _dt.datetime.fromtimestamp(int(epoch), tz=_dt.timezone.utc)
    except (ValueError, OverflowError, OSError):
        return None
    return t.strftime("%Y-%m-%d %H:%M UTC")


def _flat_config(config: Mapping, prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for k in sorted(config):
        v = config[k]
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, Mapping):
            out.extend(_flat_config(v, key))
        else:
            out.append((key, v))
    return out


def _cascade_linear_view(results: Mapping) -> dict | None:
    """The lifted cascade's rows (``cascade.linear``): each gain's interval alone and inside
    the cascade, and the time-scale separation; formatted, never computed."""
    lin = (results.get("cascade") or {}).get("linear") if isinstance(results.get("cascade"), Mapping) else None
    if not isinstance(lin, Mapping) or not isinstance(lin.get("combinations"), Mapping):
        return None
    rows, scales = [], []
    for cid, c in lin["combinations"].items():
        if not isinstance(c, Mapping):
            continue
        stable = {True: "yes (proved)", False: "NO (proved)"}.get(c.get("stable"), "undecided")
        for key, g in sorted((c.get("intervals") or {}).items()):
            rows.append({"combination": cid, "stable": stable, "rho": num(c.get("spectral_radius")),
                         "gain": f"{key} = {num(g.get('gain'))}", "alone": interval_text(g.get("alone"), key),
                         "cascade": ("no stable gain" if g.get("empty") else interval_text(g.get("cascade"), key)),
                         "method": str(g.get("method", "")).split(":")[0].split(" (")[0]})
        ts = c.get("time_scales") or {}
        own = ", ".join(f"{k} {num((v or {}).get('rate'))}" for k, v in (ts.get("loops") or {}).items())
        sep = ", ".join(f"{k}: {num(v)}" for k, v in (ts.get("separation") or {}).items())
        scales.append({"combination": cid, "own": own, "cascade": num((ts.get("cascade") or {}).get("rate")),
                       "separation": sep, "over_outer": num(ts.get("cascade_over_outer"))})
    return {"rows": rows, "scales": scales}


def _cascade_view(cas) -> dict | None:
    """The whole cascade: the reference implementation's responses and, when the document
    has it, the lifted linear model (``cascade.linear``), as key/value rows."""
    if not isinstance(cas, Mapping) or not cas:
        return None
    # the lifted linear model has its own section (``_cascade_linear_view``): not repeated here as raw rows
    return {"responses": flat_scalars({k: v for k, v in cas.items() if k != "linear"}, depth=3), "linear": None}


def build_view(results: Mapping, figures: dict, *, paper: str = DEFAULT_PAPER) -> dict:
    """Everything the templates print, read from the results document and formatted."""
    if paper not in PAPER_SIZES:
        raise ValueError(f"paper must be one of {', '.join(PAPER_SIZES)}, not {paper!r}")
    loops = results.get("loops") or {}
    cur = loops.get("current") or {}
    cyl = (loops.get("cylinder") or {}).get("branches") or {}
    vel = loops.get("velocity") or {}
    cyl_cols, cyl_variants, branch_notes = [], [], []
    for b in sorted(cyl, key=lambda s: int(s) if str(s).isdigit() else 99):
        B = cyl[b]
        if not isinstance(B, Mapping):
            continue
        regs = B.get("regions") or {}
        cyl_cols += [(f"branch {b}, region {r}", regs[r]) for r in sorted(regs)]
        cyl_variants += [(f"branch {b}, {label}", L) for label, L in _variants(B, "")]
        w = B.get("worst_region")
        branch_notes.append({"n": b, "regions": sorted(regs),
                             "worst": (f"1{w}" if w in ("A", "B") else w) if w else None})
    vel_cols = [("delay dropped (as analysed in the paper)", vel)]
    if isinstance(vel.get("with_delay"), Mapping):
        vel_cols.append(("delay kept", vel["with_delay"]))
        vel_cols += _variants(vel["with_delay"], "delay kept")
    vel_cols += _variants(vel, "delay dropped")
    config = results.get("config") or {}
    flat_cfg = dict(_flat_config(config))
    assumptions = results.get("assumptions") or {}
    claims = _claims(results)
    checks = [c for c in results.get("checks") or [] if isinstance(c, Mapping)]
    sat = _saturation(results)
    generated = _generated()
    so = sign_off(results, generated=generated)
    rests = {a["key"]: a for a in so["assumed"]}
    apps = appendices()
    return {
        "title": "Stability verification of the windrower cascade velocity controller",
        "paper": ("Foster, Strosser, Peters, Sun, “Automatic velocity control of a self-propelled windrower”, "
                  "Computers and Electronics in Agriculture 47 (2005) 41–58"),
        "generated": generated,
        "appendices": apps,
        "app": {a["id"]: a for a in apps},
        "paper_size": PAPER_SIZES[paper],
        "config_hash": results.get("config_hash", "—"),
        "schema_version": results.get("schema_version", "—"),
        "current": loop_table([("as analysed (Fig. 5)", cur)] + _variants(cur, "")) if cur else None,
        "cylinder": loop_table(cyl_cols) if cyl_cols else None,
        "cylinder_variants": loop_table(cyl_variants) if cyl_variants else None,
        "branches": branch_notes,
        "regions": _region_rows(results),
        "lmi": _lmi_view(results),
        "sensitivity": _sensitivity_view(results.get("sensitivity")),
        "signoff": so,
        "velocity": loop_table(vel_cols) if vel else None,
        "saturation": dict(zip(("rows", "tables"), side_by_side(sat, skip=("proved", "not_proved",
                                                                           "checked_numerically"))),
                           proved=list(sat.get("proved") or []), not_proved=list(sat.get("not_proved") or []),
                           checked_numerically=list(sat.get("checked_numerically") or []))
        if sat else None,
        "validation": [e for e in results.get("validation") or [] if isinstance(e, Mapping)],
        "cascade_linear": _cascade_linear_view(results),
        "robustness": _robustness_view(results.get("robustness")),
        "falsification": _falsification_view(results.get("falsification")),
        "claims": claims,
        "claim_counts": _claim_counts(claims),
        "assumptions": [{"key": k, "value": scalar_text(flat_cfg.get(k)), "why": assumptions[k],
                         "rests": (rests.get(k) or {}).get("what", "").partition(": ")[2],
                         "how": (rests.get(k) or {}).get("how", ""), "flips": bool((rests.get(k) or {}).get("flips")),
                         "href": (rests.get(k) or {}).get("href", "")} for k in sorted(assumptions)],
        "cascade": _cascade_view(results.get("cascade")),
        "config": [(k, scalar_text(v)) for k, v in sorted(flat_cfg.items())],
        "versions": sorted((results.get("versions") or {}).items()),
        "checks": checks,
        "check_counts": {s: sum(1 for c in checks if c.get("status", "pass" if c.get("passed") else "fail") == s)
                         for s in ("pass", "fail", "inconclusive", "info", "waived")},
        "figures": figures,
        "absent_sections": {"regions": not results.get("regions"), "lmi": not results.get("lmi"),
                            "validation": not results.get("validation")},
    }


# --------------------------------------------------------------------------- writing

def _env():
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)), autoescape=jinja2.select_autoescape(
        enabled_extensions=("html", "html.j2"), default_for_string=False), trim_blocks=True, lstrip_blocks=True,
        keep_trailing_newline=True, undefined=jinja2.StrictUndefined)
    from ..gate.records import admissible_text
    env.filters.update(num=num, pct=pct, md=_md_cell, scalar=scalar_text, anchor=anchor, ids=ids, ident=ident,
                       admissible=admissible_text)
    return env


def _css() -> str:
    return (TEMPLATES / "report.css").read_text(encoding="utf-8")


def write_report(results: dict, out_dir, figures: dict, *, paper: str = DEFAULT_PAPER) -> None:
    """Write ``out_dir/index.html``, ``report.md``, ``results.json`` and ``figures/``.

    Parameters
    ----------
    results : dict
        The results document (:func:`windrower_verify.results.build_results`).
    out_dir : path
        Created if missing.
    figures : dict
        ``{name: path}`` of SVG files, or ``{name: {"path": ..., "caption": ...}}``, or
        ``{name: {"absent": "reason", "caption": ...}}`` for a figure that could not be
        made (the report says so in its section).  Names start with ``rlocus.``,
        ``step.``, ``sweep.`` or ``sim.``; the loop name after the prefix chooses the
        section (``sim.*``: the validation section).
    """
    out = Path(out_dir)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    view = build_view(results, _figures(figures or {}, fig_dir), paper=paper)
    env = _env()
    html = env.get_template("index.html.j2").render(v=view, css=_css())
    md = env.get_template("report.md.j2").render(v=view)
    (out / "index.html").write_text(html, encoding="utf-8")
    (out / "report.md").write_text(md, encoding="utf-8")
    from ..results import write_json
    write_json(results, out / "results.json")
    sens = results.get("sensitivity")
    if isinstance(sens, Mapping) and sens:  # the study itself, so that `report --sensitivity` reads it back
        write_json({k: v for k, v in sens.items() if k != "stale"}, out / "sensitivity.json")


# --------------------------------------------------------------------------- figures

def _loop_obj(results: Mapping, name: str) -> Mapping:
    """A catalogue loop's object in the results document ({} when absent)."""
    from .. import catalogue
    try:
        return catalogue.get(name).find(results) or {}
    except KeyError:
        return {}


def _draw(figs: dict, key: str, caption: str, draw) -> None:
    """Draw one figure into ``figs``; a figure that cannot be drawn from its data is recorded
    as absent, with the reason, and the report says so."""
    try:
        figs[key] = {"path": draw(), "caption": caption}
    except Exception as exc:  # noqa: BLE001 - the report names what is missing
        figs[key] = {"absent": f"{type(exc).__name__}: {exc}", "caption": caption}


def collect_figures(results: Mapping, fig_dir, *, progress=None) -> dict:
    """Draw every figure the report shows into ``fig_dir`` from the results document's
    ``figure_data`` and ``robustness`` (nothing is computed here); ``{name: spec}`` for
    :func:`write_report`."""
    import numpy as np

    from ..analysis.rootlocus import Locus
    from ..figures import style as ps
    from ..figures.rootlocus import plot_locus, plot_overlay
    from ..catalogue import BRANCH_REGIONS
    from ..analysis.sweep import SweepResult
    from ..figures.scenarios import plot_scenario
    from ..figures.sweep import plot_sweep
    from ..figures.step import plot_step
    from ..sim.scenarios import SCENARIOS, ScenarioResult
    from types import MappingProxyType

    fig_dir = Path(fig_dir)
    fig_dir.mkdir(parents=True, exist_ok=True)
    step = progress or (lambda _m: None)
    data = results.get("figure_data") or {}
    figs: dict = {}
    if not data:
        figs["rlocus.current"] = {"absent": "the results document carries no figure_data", "caption": "Figures"}
    with ps.context():
        for name, d in (data.get("rlocus") or {}).items():
            step(f"root locus {name}")
            L = _loop_obj(results, name)
            p = fig_dir / f"rlocus.{name}.svg"
            _draw(figs, f"rlocus.{name}", f"Root locus: {L.get('title', name)} (cf. Figs. 5 and 10)",
                  lambda d=d, p=p: plot_locus(Locus.from_dict(d), p))
        rl = data.get("rlocus") or {}
        for b, sides in BRANCH_REGIONS.items():  # Fig. 10: a branch's regions 1A and 1B on one plot
            names = [f"cylinder.branch{b}.{s}" for s in sides]
            if len(names) < 2 or not all(n in rl for n in names):
                continue
            step(f"root loci cylinder.branch{b}, regions overlaid")
            p = fig_dir / f"rlocus.cylinder.branch{b}.svg"

            def overlay(names=names, p=p):
                lcs = [Locus.from_dict(rl[n]) for n in names]
                return plot_overlay(lcs, p)
            _draw(figs, f"rlocus.cylinder.branch{b}",
                  f"Root loci of the cylinder loop, branch {b}, in regions {' and '.join('1' + s for s in sides)} "
                  "overlaid (cf. Fig. 10): the same curve at different gains, each region's closed-loop poles and "
                  "stability bound marked", overlay)
        for name, d in (data.get("step") or {}).items():
            L = _loop_obj(results, name)
            step(f"step response {name}")
            p = fig_dir / f"step.{name}.svg"
            _draw(figs, f"step.{name}", f"Step response with the dominant-pole envelope: {L.get('title', name)}",
                  lambda d=d, L=L, name=name, p=p: (plot_step(d, L, name, p), p)[1])
        for key, d in (data.get("sweep") or {}).items():
            name = key.removesuffix(".2d")
            L = _loop_obj(results, name)
            step(f"stability map {key}")
            names = tuple(d["names"])
            cap = f"Stability map over {' and '.join(names)}: {L.get('title', name)}"
            p = fig_dir / f"sweep.{key}.svg"

            def sweep_fig(d=d, names=names, p=p, L=L, name=name):
                res = SweepResult(names, np.asarray(d["axis0"], dtype=float),
                                  np.asarray(d["axis1"], dtype=float) if "axis1" in d else None,
                                  np.asarray(d["stable"], dtype=bool), np.asarray(d["spectral_radius"], dtype=float),
                                  name, tuple(d["shipped"]), bool(d["shipped_stable"]), float(d["shipped_radius"]),
                                  d["gain_key"])
                return plot_sweep(res, p, bounds=tuple(L.get("gain_interval") or (None, None)))
            _draw(figs, f"sweep.{key}", cap, sweep_fig)
        for name, d in (data.get("scenarios") or {}).items():
            step(f"simulation {name}")
            cap = f"Reference implementation, scenario {name}: {SCENARIOS.get(name, name)}" + (
                f" (plotted every {d['decimation']}th sample, the 20 Hz controller rate)" if d.get("decimation", 1) > 1 else "")
            p = fig_dir / f"sim.{name}.svg"

            def sim_fig(d=d, name=name, p=p):
                cols = MappingProxyType({k: np.asarray(v, dtype=float) for k, v in d["columns"].items()})
                plot_scenario(ScenarioResult(name, SCENARIOS.get(name, name), cols,
                                             MappingProxyType(dict(d.get("meta") or {}))), p)
                return p
            _draw(figs, f"sim.{name}", cap, sim_fig)
        figs.update(_robustness_figure(results, fig_dir, step))
        sec = results.get("falsification")
        if isinstance(sec, Mapping) and sec:
            from ..figures.falsify import plot_search
            p = fig_dir / "sim.falsification.svg"
            _draw(figs, "sim.falsification", "Falsification: least robustness so far against simulations, the search "
                  "(CMA-ES after a uniform warm-up) and uniform random sampling, per requirement",
                  lambda: plot_search(dict(sec), p))
    return figs


def _violation_text(e: Mapping) -> str | None:
    """The worst violation in the requirement's own units and its time, when the
    falsification entry records it (``violation``: ``amount``/``value``, ``unit``,
    ``time``/``time_s``, ``band``; on the entry or on its counterexample point)."""
    for src in (e, e.get("counterexample") if isinstance(e.get("counterexample"), Mapping) else {}):
        v = src.get("violation")
        if isinstance(v, Mapping) and v:
            amount = v.get("amount", v.get("value"))
            unit = v.get("unit") or ""
            at = v.get("time", v.get("time_s"))
            band = v.get("band")
            return (f"{scalar_text(amount)} {unit}".strip() + (f" at t = {scalar_text(at)} s" if at is not None else "")
                    + (f" (band {scalar_text(band)} {unit})".rstrip() if band is not None else ""))
    return None


def _falsification_view(sec) -> list | None:
    """Rows of the falsification table (requirement, result, least robustness and, when the
    entry records it, the violation in the requirement's units and its time, simulations to
    the first violation, the random baseline's figures, the counterexample's inputs with
    the search space's units)."""
    if not isinstance(sec, Mapping) or not sec:
        return None
    rows = []
    for rid, e in sec.items():
        if not isinstance(e, Mapping):
            continue
        rnd = e.get("random") or {}
        cex = e.get("counterexample") or {}
        space = e.get("space") if isinstance(e.get("space"), Mapping) else {}
        values = cex.get("values") if isinstance(cex.get("values"), Mapping) else {}
        if values:
            inputs = {k: f"{scalar_text(v)} {(space.get(k) or {}).get('unit', '') if isinstance(space.get(k), Mapping) else ''}".strip()
                      for k, v in values.items() if not isinstance(v, (dict, list))}
        else:
            inputs = {k: scalar_text(v) for k, v in cex.items()
                      if k not in ("config_overrides", "config_hash", "robustness") and not isinstance(v, (dict, list))}
        rows.append({"id": rid, "section": e.get("section"), "falsified": bool(e.get("falsified")),
                     "min_robustness": e.get("min_robustness"), "unit": e.get("robustness_unit"),
                     "violation": _violation_text(e), "sims": e.get("simulations_to_violation"),
                     "budget": e.get("budget"), "random_falsified": bool(rnd.get("falsified")),
                     "random_min": rnd.get("min_robustness"), "random_sims": rnd.get("simulations_to_violation"),
                     "inputs": ", ".join(f"{k} = {v}" for k, v in sorted(inputs.items()))})
    return rows


def _robustness_view(rob) -> dict | None:
    """Rows of the Monte-Carlo summary: metric, percentiles, spec and fraction meeting it."""
    if not isinstance(rob, Mapping) or not rob.get("summary"):
        return None
    specs = rob.get("specs") or {}
    rows = []
    for m, summ in rob["summary"].items():
        spec = specs.get(m) or {}
        rows.append({"metric": m, "p5": summ.get("p5"), "p50": summ.get("p50"), "p95": summ.get("p95"),
                     "p99": summ.get("p99"),
                     "spec": (f"{spec.get('sense', '')} {scalar_text(spec.get('limit'))}" if spec else "—"),
                     "fraction": spec.get("fraction_meeting"), "source": spec.get("source", "")})
    return {"runs": rob.get("runs"), "seed": rob.get("seed"), "rows": rows,
            "all": (rob.get("fraction_meeting") or {}).get("all"),
            "terrain_scale": rob.get("terrain_scale_calibrated"),
            "ranges": flat_scalars(rob.get("ranges") or {}, depth=2)}


def _robustness_figure(results: Mapping, fig_dir: Path, step) -> dict:
    rob = results.get("robustness")
    cap = "Monte-Carlo robustness of the reference implementation"
    if not isinstance(rob, Mapping) or not rob.get("runs"):
        return {"sim.montecarlo": {"absent": "the results document has no robustness section", "caption": cap}}
    step("Monte-Carlo campaign figure")
    from ..analysis.montecarlo import campaign_from_dict
    from ..figures.montecarlo import plot_campaign
    p = fig_dir / "sim.montecarlo.svg"
    figs: dict = {}
    _draw(figs, "sim.montecarlo", f"{cap}: {rob['runs']} runs, seed {rob['seed']}; spec lines and the shipped "
          "plant marked", lambda: plot_campaign(campaign_from_dict(rob), p))
    return figs


#: The falsification file a report keeps beside its index.html (``report --falsification FILE``).
FALSIFICATION_FILE = "falsification.json"
REPORT_ENTRIES = ("index.html", "report.md", "results.json", "sensitivity.json", FALSIFICATION_FILE, "figures")


def render_report(results: Mapping, out_dir, *, progress=None, extra_files: Mapping[str, bytes] | None = None,
                  paper: str = DEFAULT_PAPER) -> None:
    """Draw the figures from the results document and write the report into ``out_dir``
    (``results`` must carry ``figure_data`` and, for the gate table, ``checks``).

    The report is written into a sibling directory and swapped in whole, so that a kill at
    any moment leaves the previous report or the new one (:func:`outputs.atomic_directory`);
    the figures' temporary directory is removed on every exit path."""
    from ..outputs import atomic_directory, temporary_directory

    with temporary_directory("wv-figs-") as tmp:
        figures = collect_figures(results, tmp, progress=progress)
        with atomic_directory(out_dir, allowed=REPORT_ENTRIES, what="--out") as new:
            write_report(dict(results), new, figures, paper=paper)
            for name, data in sorted((extra_files or {}).items()):  # e.g. the falsification file, verbatim
                if name not in REPORT_ENTRIES:
                    raise ValueError(f"{name!r} is not a report entry")
                (Path(new) / name).write_bytes(data)


def cmd_report(params, out_dir, *, pinned_versions: dict | None = None, falsify_budget: int | None = None,
               sensitivity=None, falsification=None, paper: str = DEFAULT_PAPER,
               inputs: Mapping | None = None, cache=None) -> int:
    """``windrower-verify report``: the results document (every analysis, once), the gate's
    checks over it, then the report drawn from it; 0 when written.

    ``pinned_versions`` replaces the tool and library versions of this environment (the
    staleness test regenerates the committed report with the versions it records, so
    that only a change of code or configuration makes it stale).  ``inputs``
    (``{"config_file": path or None, "overrides": [KEY=VALUE, ...]}``) names the gain file
    and the ``--set`` items in the document's ``inputs`` (the title block); None for the
    shipped design, which the title block then names as such."""
    from ..gate import run_gate
    from ..outputs import check_output_dir
    from ..results import build_results

    check_output_dir(out_dir, allowed=REPORT_ENTRIES, what="--out")  # before the work, not after
    if sensitivity is not None:  # read (and checked) before the work, too
        from ..sensitivity import load_sensitivity
        load_sensitivity(sensitivity)
    extra = {}
    verified = None
    if falsification is not None:  # read once, checked, replayed and kept as it was read
        from ..config import read_input_text
        from ..falsify.replay import verify_counterexamples
        from ..results_schema import DOCUMENTS, parse_document
        text = read_input_text(falsification, what="falsification", key="--falsification",
                               max_bytes=DOCUMENTS["falsification"].max_bytes)
        doc = parse_document(text, "falsification", file=str(falsification), what="--falsification")
        verified = verify_counterexamples(doc["requirements"], params, source=str(falsification))
        extra[FALSIFICATION_FILE] = text.encode("utf-8")
    from ..progress import stage
    stage("results (every analysis)")
    results = build_results(params, progress=stage, falsify_budget=falsify_budget, cache=cache)
    if pinned_versions is not None:
        results["versions"] = dict(pinned_versions)
    if inputs is not None:
        results["inputs"] = {"config_file": inputs.get("config_file"), "overrides": list(inputs.get("overrides") or ())}
    if sensitivity is not None:
        from ..sensitivity import attach
        results = attach(results, sensitivity)
    if falsification is not None:
        from ..results import attach_falsification
        stage("claims ledger with the falsification file")
        results = attach_falsification(params, results, falsification, verified=verified)
    stage("gate checks")
    # the failing falsify checks name the copy the report keeps beside index.html
    results = run_gate(params, results=results,
                       replay_file=FALSIFICATION_FILE if falsification is not None else None).results_with_checks()
    render_report(results, out_dir, progress=lambda msg: stage(f"figure: {msg}"), extra_files=extra, paper=paper)
    stage(f"written to {out_dir}")
    return 0
