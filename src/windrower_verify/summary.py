"""Plain-text summaries of a results document (stdout of ``analyze`` and ``claims``).

Reads the results document only; computes nothing.
"""

from __future__ import annotations

from .textwrap_words import wrap as _wrap


def _f(x, nd=4):
    if x is None:
        return "inf"
    return f"{x:.{nd}g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.3e}"


def _pole(p):
    re, im = p
    return f"{re:.4f}" if im == 0 else f"{re:.4f}{'+' if im > 0 else '-'}j{abs(im):.4f}"


def _loop_rows(doc: dict):
    """(label, loop object) of every catalogue loop the document carries, in catalogue order."""
    from . import catalogue
    for e in catalogue.entries():
        o = e.find(doc)
        if o is not None:
            yield e.label + ("" if e.model == "paper" else f" [{e.model}]"), o


def _interval(itv) -> str:
    if not isinstance(itv, (list, tuple)):
        return "n/a"
    if len(itv) == 0:
        return "empty"
    lo, hi = itv
    return f"{_f(lo) if lo is not None else '-inf'} < K < {_f(hi)}"


def format_loops(doc: dict) -> str:
    head = (f"{'loop':44} {'gain':>14} {'stable interval':>22} {'robust interval':>22} {'dominant pole':>18} "
            f"{'zeta':>7} {'ts5%':>8} {'GM dB':>7} {'PM deg':>7}  stable")
    lines = [head, "-" * len(head)]
    for label, o in _loop_rows(doc):
        gain = f"{o['gain_key'].split('.')[-1]}={_f(o['gain'])}"
        if o.get("error"):
            lines.append(f"{label:44} {gain:>14}  not analysed: {o['error']}")
            continue
        rob = (o.get("robust") or {}).get("gain_interval")
        m = o["margins"]
        lines.append(f"{label:44} {gain:>14} {_interval(o['gain_interval']):>22} "
                     f"{(_interval(rob) if rob is not None else '-'):>22} {_pole(o['dominant_pole']):>18} "
                     f"{_f(o['damping_ratio'], 3):>7} {_f(o['settling_time_5pct'], 3):>8} "
                     f"{_f(m['gain_margin_db'], 3):>7} {_f(m['phase_margin_deg'], 3):>7}  "
                     f"{'yes' if o['stable'] else 'NO'}")
    return "\n".join(lines) + "\n"


def format_claims(claims: list, width: int = 110) -> str:
    counts = {}
    for c in claims:
        counts[c["verdict"]] = counts.get(c["verdict"], 0) + 1
    out = [f"{'id':20} {'verdict':32} computed", "-" * width]
    from .claims.vocabulary import RANK
    for c in sorted(claims, key=lambda c: (RANK.get(c["verdict"], 9), claims.index(c))):
        head = _wrap(f"{c['id']:20} {c['verdict']:32} {c['computed']}", width,
                             subsequent_indent=" " * 54, drop_whitespace=False) or [""]
        out.extend(line.rstrip() for line in head)
        for ln in _wrap(c["note"], width - 6):
            out.append("      " + ln)
    out.append("-" * width)
    out.append("verdicts: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: RANK.get(kv[0], 9))))
    return "\n".join(out) + "\n"


def format_summary(doc: dict) -> str:
    parts = [f"windrower-verify analysis (config {doc['config_hash'][:12]})", "", "Linear loops", format_loops(doc)]
    if doc.get("regions"):
        parts += ["Valve regions (Sec. 2.5)"]
        for reg, r in sorted(doc["regions"].items()):
            parts.append(f"  {reg}: {r.get('verdict')}")
        parts.append("")
    if doc.get("lmi"):
        lmi = doc["lmi"]
        parts += [f"Switched-system LMI: {lmi.get('status')}, certificate verified exactly: {lmi.get('certificate_verified')}", ""]
    if doc.get("validation"):
        ok = sum(1 for v in doc["validation"] if v.get("agrees"))
        off = [f"{v.get('id')}" + ("" if v.get("gating") is not False else " (informational)")
               for v in doc["validation"] if not v.get("agrees")]
        parts += [f"Validation against the reference implementation: {ok}/{len(doc['validation'])} agree"
                  + (f"; disagree: {', '.join(off)}" if off else ""), ""]
    rob = doc.get("robustness")
    if rob and rob.get("fraction_meeting"):
        frac = rob["fraction_meeting"]
        each = ", ".join(f"{k} {100 * v:.1f} %" for k, v in frac.items() if k != "all")
        parts += [f"Monte-Carlo robustness ({rob['runs']} runs, seed {rob['seed']}): runs meeting each spec: {each}; "
                  f"all together {100 * frac['all']:.1f} %", ""]
    parts += ["Claims ledger", format_claims(doc["claims"])]
    from .report.signoff import assumption_keys
    parts += [f"{len(assumption_keys(doc))} configuration values are assumptions (not printed in the paper); "
              "see the report or results.json 'assumptions'."]
    return "\n".join(parts) + "\n"
