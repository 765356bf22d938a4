"""The documentation's generated reference pages, as reStructuredText.

* :func:`config_reference` - every configuration key of the shipped design, from the one
  domain declaration (:data:`windrower_verify.config.domains.DOMAINS`): type, unit, domain,
  shipped value, and whether the value is an assumption (with its reasoning), then the rules
  between keys and the size limits;
* :func:`check_reference` - every family of gate checks (:data:`CHECK_FAMILIES`) with what
  passes, the kind of evidence and the keys that cause a failure, then the check ids of
  every gated loop of the catalogue (:mod:`windrower_verify.catalogue`), the requirements of
  the falsification search and the claims of the paper.

The Sphinx sources (``docs/``) insert them with the ``windrower-reference`` directive
(``docs/_ext/wv_reference.py``); nothing here needs Sphinx, so the tests check that the
pages cover every key and every check family without building the documentation.
``python -m windrower_verify.reference config|checks`` prints a page.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

__all__ = ["CHECK_FAMILIES", "CheckFamily", "config_reference", "check_reference", "commands", "command_help", "undocumented_checks", "main"]


@dataclass(frozen=True)
class CheckFamily:
    """One family of gate checks: the first part of their ids."""

    family: str
    ids: str          # the id pattern
    passes: str       # when a check of the family passes
    evidence: str     # proved / checked numerically / simulated
    keys: str         # the configuration keys a failure names


#: The families of gate checks (the first part of a check id), in the gate's order.
CHECK_FAMILIES = (
    CheckFamily("stability", "stability.LOOP", "the configured gain lies inside the loop's stable gain interval",
                "proved: exact (rational or closed-form) or certified interval bounds", "the loop's gain key"),
    CheckFamily("robust_stability", "robust_stability.LOOP",
                "the configured gain lies inside the interval stable for every plant of the declared uncertainty",
                "proved where the worst case is exact, else checked numerically on a grid (the report says which)",
                "the loop's gain key, the ``*_rel_uncertainty`` keys"),
    CheckFamily("gain_margin", "gain_margin.LOOP", "the gain margin reaches ``specs.min_gain_margin_db``",
                "checked numerically (frequency response of the sampled loop)", "the loop's gain and plant keys"),
    CheckFamily("phase_margin", "phase_margin.LOOP", "the phase margin reaches ``specs.min_phase_margin_deg``",
                "checked numerically (frequency response of the sampled loop)", "the loop's gain and plant keys"),
    CheckFamily("robust_gain_margin", "robust_gain_margin.LOOP",
                "the worst-case gain margin over the uncertainty box reaches the same minimum",
                "checked numerically (grid over the box)", "the loop's gain key, the ``*_rel_uncertainty`` keys"),
    CheckFamily("robust_phase_margin", "robust_phase_margin.LOOP",
                "the worst-case phase margin over the uncertainty box reaches the same minimum",
                "checked numerically (grid over the box)", "the loop's gain key, the ``*_rel_uncertainty`` keys"),
    CheckFamily("spec", "spec.LOOP.damping, spec.LOOP.settling_time, spec.LOOP.overshoot, spec.cascade.*",
                "the loop's damping, settling time and overshoot meet the paper's specs (``specs.*``); the "
                "``spec.cascade.*`` checks measure the whole reference cascade's responses",
                "computed from the closed-loop poles and the linear step; the cascade ones simulated",
                "the loop's gain and compensator keys; ``specs.*`` come from a policy file only"),
    CheckFamily("switched", "switched.certificate",
                "a common quadratic Lyapunov function of every cylinder mode is found and re-checked in exact "
                "rational arithmetic", "proved (certificate checked exactly)", "the cylinder compensator keys"),
    CheckFamily("validation", "validation.ENTRY",
                "the reference implementation agrees with the analysis it validates (entries that compare with "
                "the paper's identified model or experiment are reported, not gated)", "simulated",
                "the keys of the loop the entry runs"),
    CheckFamily("falsify", "falsify.REQUIREMENT",
                "the falsification search found no violation of the requirement within its budget (present when "
                "the gate or report ran with ``--falsify-budget N`` or ``--falsification FILE``)",
                "simulated: a search, never a proof of absence", "the requirement's experiment keys"),
)


def _cell(text) -> str:
    return " ".join(str(text).split()) or "\\-"


def _esc(text) -> str:
    """Free text from the package's data (a note, a reading, a printed sentence) as plain
    reStructuredText: no markup character of it starts markup (``|x|`` is an absolute value,
    not a substitution)."""
    import re
    t = str(text).replace("\\", "\\\\")
    t = re.sub(r"([*`|])", r"\\\1", t)
    return re.sub(r"_(?=\W|$)", r"\\_", t)


def _md(text) -> str:
    """Text with Markdown code spans (```x```) as reStructuredText: literals, the rest escaped
    (a literal touching a letter is joined with an escaped space, as reStructuredText needs)."""
    parts = str(text).split("`")
    if len(parts) % 2 == 0:          # an unpaired backtick: plain text, escaped
        return _esc(text)
    out = ""
    for i, p in enumerate(parts):
        if not (i % 2 and p):
            out += _esc(p)
            continue
        if out and (out[-1].isalnum() or out[-1] in ")_"):
            out += "\\ "
        out += f"``{p}``"
        nxt = parts[i + 1] if i + 1 < len(parts) else ""
        if nxt[:1].isalnum() or nxt[:1] == "(":
            out += "\\ "
    return out


def _list_table(title: str, header: list[str], rows: list[list[str]], widths: str) -> list[str]:
    out = [f".. list-table:: {title}", "   :header-rows: 1", f"   :widths: {widths}", ""]
    for row in [header] + rows:
        out.append("   * - " + _cell(row[0]))
        out.extend("     - " + _cell(c) for c in row[1:])
    return out + [""]


def _literal(value) -> str:
    from .config.domains import _default_text
    text = _default_text(value)
    return f"``{text}``" if text else "\\-"


def config_reference() -> str:
    """The configuration reference (reStructuredText): one row per key of the shipped design."""
    from .config import assumptions
    from .config.domains import DOMAINS, LIMITS, RULES
    from .config.shipped import shipped_flat

    flat = shipped_flat()
    why = assumptions()
    out = ["Every key of the shipped design (``paper.toml``, ``plant.toml``, ``montecarlo.toml``, "
           "``falsify.toml``), from the one domain declaration :data:`windrower_verify.config.domains.DOMAINS`. "
           "A gain file sets any of them (``--config FILE``), as does ``--set KEY=VALUE``; a value outside its "
           "domain is refused with the file, line and key (exit 2). "
           f"{len(why)} of the {len(flat)} values are *assumptions*: the paper does not print them; the last "
           "column gives the reasoning.", ""]
    tables: dict[str, list[str]] = {}
    for key in sorted(flat):
        tables.setdefault(key.split(".", 1)[0], []).append(key)
    for table, keys in tables.items():
        out += [f".. _config-{table}:", "", f"``[{table}]``", "-" * (len(table) + 6), ""]
        rows = []
        for key in keys:
            d = DOMAINS.get(key)
            kind, unit, dom = (d.kind, d.unit, d.describe() + (f" ({d.note})" if d.note else "")) if d else \
                ("?", "?", "not declared")
            rows.append([f"``{key}``", kind, unit, _md(dom), _literal(flat[key]),
                         ("assumption: " + _md(why[key])) if key in why else ""])
        out += _list_table(f"{len(keys)} keys", ["key", "type", "unit", "domain", "shipped", "note"], rows,
                           "26 8 6 20 12 28")
    out += ["Rules between keys", "------------------", "",
            "Checked on the merged configuration; the error names the key you set, with its line.", ""]
    out += [f"- {_cell(_md(r.text))}" for r in RULES] + [""]
    out += ["Size limits", "-----------", ""]
    out += [f"- ``{k}`` = {v:,}" for k, v in LIMITS.items()] + [""]
    return "\n".join(out) + "\n"


def check_reference() -> str:
    """The check reference (reStructuredText): the families, then the ids of the catalogue's
    gated loops, the falsification requirements and the claims."""
    from . import catalogue
    from .config import default_params
    from .gate.checks import SPEC_TAILS, spec_applies

    specs = default_params().specs
    model = specs.model if hasattr(specs, "model") else "hardware"
    out = ["The gate (``windrower-verify gate``, and ``report``, which runs it) decides one check per row "
           "below; a check *fails*, *passes*, is *inconclusive* (the evidence could not be computed) or is "
           "*reported without gating* (``info``).  A red check names the configuration key that causes it "
           "(with its line in your gain file).  Exit code 0: every gated check passes; 1: one fails or is "
           "inconclusive; 2: unusable input.", "", "Check families", "--------------", ""]
    out += _list_table("families", ["family", "ids", "passes when", "evidence", "keys a failure names"],
                       [[f"``{f.family}``", f"``{f.ids}``", f.passes, f.evidence, f.keys] for f in CHECK_FAMILIES],
                       "14 20 30 20 16")
    out += ["Loops", "-----", "", "LOOP is one of the catalogue's gated loops (:mod:`windrower_verify.catalogue`):", ""]
    rows = []
    for e in catalogue.entries(gated=True):
        specs = [t for t in SPEC_TAILS if spec_applies(e.check_id, t, model) is not False]
        rows.append([f"``{e.check_id}``", _esc(e.label), f"{e.section}, {e.model} model", f"``{e.gain_key}``",
                     ", ".join(f"``spec.{e.check_id}.{t}``" for t in specs) or "none"])
    out += _list_table("gated loops", ["LOOP", "loop", "source", "gain key", "spec checks"], rows, "22 24 16 16 22")
    out += ["Falsification requirements", "--------------------------", "",
            "REQUIREMENT is one of ``spec/requirements.toml`` (Signal Temporal Logic over the reference cascade):", ""]
    rows = [[f"``{r}``", f"Sec. {e.get('section', '')}", e.get("experiment", ""), _esc(e.get("reading", ""))]
            for r, e in _requirements().items()]
    out += _list_table("requirements", ["REQUIREMENT", "source", "experiment", "reading"], rows, "18 10 14 58")
    out += ["Claims of the paper", "-------------------", "",
            "The claims ledger (``windrower-verify claims``) decides each statement of ``spec/claims.toml``; its "
            "verdicts are reported, not gated.", ""]
    rows = [[f"``{c}``", _esc(e.get("source", "")), _esc(e.get("printed", e.get("statement", "")))]
            for c, e in _claims().items()]
    out += _list_table("claims", ["claim", "source", "printed"], rows, "22 14 64")
    return "\n".join(out) + "\n"


def undocumented_checks(check_ids) -> list[str]:
    """The check ids (of a gate run) that the check reference does not cover: a family not
    in :data:`CHECK_FAMILIES`, a loop not in the catalogue's gated loops, a spec tail the
    loops table does not list, a requirement not in ``spec/requirements.toml``."""
    from . import catalogue
    families = {f.family for f in CHECK_FAMILIES}
    loops = {e.check_id for e in catalogue.entries(gated=True)}
    page = check_reference()
    out = []
    for cid in check_ids:
        fam, _, rest = str(cid).partition(".")
        if fam not in families:
            out.append(cid)
        elif fam in ("stability", "robust_stability", "gain_margin", "phase_margin", "robust_gain_margin",
                     "robust_phase_margin") and rest not in loops and not rest.startswith("cascade."):
            out.append(cid)
        elif fam == "spec" and not rest.startswith("cascade") and f"``{cid}``" not in page:
            out.append(cid)
        elif fam == "falsify" and rest not in _requirements():
            out.append(cid)
    return out


def _spec_file(name: str) -> dict:
    import tomllib
    from importlib import resources
    return tomllib.loads(resources.files("windrower_verify.spec").joinpath(name).read_text(encoding="utf-8"))


def _requirements() -> dict:
    return {k: v for k, v in _spec_file("requirements.toml").items() if isinstance(v, dict)}


def _claims() -> dict:
    doc = _spec_file("claims.toml")
    items = doc.get("claim") if isinstance(doc.get("claim"), list) else None
    if items is not None:
        return {str(c.get("id")): c for c in items if isinstance(c, dict)}
    return {k: v for k, v in doc.items() if isinstance(v, dict)}


def _subparsers() -> dict:
    import argparse
    from .cli import build_parser
    for action in build_parser()._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def commands() -> list[str]:
    """The commands of ``windrower-verify``, in the parser's order."""
    return list(_subparsers())


def command_help(name: str, width: int = 88) -> str:
    """``windrower-verify NAME --help`` as the parser prints it, ``width`` columns wide."""
    import os
    subs = _subparsers()
    if name not in subs:
        raise KeyError(f"no command {name!r}; the commands are {', '.join(subs)}")
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)
    try:
        return subs[name].format_help()
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


PAGES = {"config": config_reference, "checks": check_reference}


def main(argv: list[str] | None = None) -> int:
    """``python -m windrower_verify.reference config|checks``: print a reference page."""
    args = sys.argv[1:] if argv is None else list(argv)
    if len(args) != 1 or args[0] not in PAGES:
        sys.stderr.write(f"usage: python -m windrower_verify.reference {{{'|'.join(PAGES)}}}\n")
        return 2
    sys.stdout.write(PAGES[args[0]]())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
