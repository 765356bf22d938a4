"""The ``falsify`` and ``simulate --replay`` commands (called by :mod:`windrower_verify.cli`)."""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType
from typing import Sequence

from ..config import ConfigError, Params
from . import requirements as R

__all__ = ["cmd_falsify", "cmd_replay", "cmd_list"]


def cmd_list() -> int:
    """One requirement id per line, then its section and reading."""
    reqs = R.load_requirements()
    w = max(len(r.id) for r in reqs)
    for r in reqs:
        print(f"{r.id:{w}}  Sec. {r.section}, {r.experiment}: {r.reading}")
    return 0


def cmd_falsify(params: Params, ids: Sequence[str] = (), *, all_: bool = False, list_: bool = False,
                budget: int | None = None, seed: int = 0, out: str | None = None, plot: str | None = None,
                scheduler: str | None = None) -> int:
    """``windrower-verify falsify [REQ ...|--all] --budget N --seed S --out cex.json [--plot FIG]
    [--scheduler ADDR]``; ``--list`` names the requirements.  Exit 1 when a requested
    requirement is falsified, 0 when none is, 2 on bad input."""
    from ..figures.falsify import check_figure_path, plot_search
    from .replay import write_counterexamples
    from .search import _check_int, describe, falsify, section_from
    if list_:
        return cmd_list()
    from ..outputs import check_distinct, check_output_path
    reqs = R.select(tuple(ids), all_)
    if out is None:
        raise ConfigError("--out FILE.json is required (the counterexamples, for simulate --replay)", file="falsify")
    check_output_path(out, suffixes=(".json",), what="--out")
    if plot is not None:
        check_output_path(check_figure_path(plot), suffixes=(".png", ".svg"), what="--plot")
    check_distinct({"--out": out, "--plot": plot})
    if scheduler is not None and not isinstance(scheduler, str):
        raise ConfigError(f"expected a scheduler address, found {scheduler!r}", file="--scheduler")
    n = _check_int("--budget", params.falsify.budget if budget is None else budget, 1)
    s = _check_int("--seed", seed, 0)
    found = falsify(params, reqs, n, s, scheduler)
    section = section_from(params, found, n, s)
    write_counterexamples(section, out, budget=n, seed=s)
    if plot is not None:
        plot_search(section, plot)
    w = max(len(r) for r in section)
    for rid, e in section.items():
        rnd = e["random"]
        mine = describe(e)
        theirs = (f"falsified after {rnd['simulations_to_violation']}" if rnd["falsified"] else "not falsified")
        print(f"{rid:{w}}  {mine}, min robustness {_fmt(e['min_robustness'])} "
              f"(random: {theirs}, min {_fmt(rnd['min_robustness'])})")
    n_f = sum(1 for e in section.values() if e["falsified"] or e.get("violated_at_nominal_point"))
    print(f"falsify: {n_f} of {len(section)} requirements falsified within {n} simulations each (seed {s}); "
          f"wrote {out}" + (f" and {plot}" if plot else ""))
    return 1 if n_f else 0


def _fmt(x) -> str:
    return "-inf (diverged)" if x is None else f"{x:.4g}"


def cmd_replay(path: str, out: str | None = None, plot: str | None = None, *, requirement: str | None = None,
               each: bool = False) -> int:
    """``windrower-verify simulate --replay cex.json [--requirement REQ | --each] [--out FILE.csv] [--plot FIG]``.

    Replays every requirement of the file, or only ``requirement``.  One run writes one
    ``--out`` file and one ``--plot`` figure: a file of several requirements needs
    ``--requirement REQ`` to choose one, or ``--each`` to ask for one file per requirement
    (``.REQ`` before the suffix); otherwise a usage error before any work.  Exit 0 when
    every robustness agrees to 1e-9, 1 otherwise.
    """
    from .. import sim
    from ..outputs import atomic_write_text, check_distinct, check_output_path
    from ..figures.falsify import check_figure_path, plot_replay
    from .replay import REPLAY_TOL, read_counterexamples, replay
    if out is not None:
        check_output_path(out, suffixes=(".csv",), what="--out")
    if plot is not None:
        check_output_path(check_figure_path(plot), suffixes=(".png", ".svg"), what="--plot")
    entries = read_counterexamples(path)
    if requirement is not None:
        if requirement not in entries:
            from ..config import did_you_mean
            raise ConfigError(f"no requirement {requirement!r} in this file (it holds {', '.join(entries)})"
                              + did_you_mean(requirement, entries), file=str(path), key="--requirement")
        entries = {requirement: entries[requirement]}
    if len(entries) > 1 and (out is not None or plot is not None) and not each:
        raise ConfigError(f"the file holds {len(entries)} requirements ({', '.join(entries)}): one run writes one "
                          "--out and one --plot file; choose one with --requirement REQ, or ask for one file per "
                          "requirement (FILE.REQ.csv) with --each", file=str(path), key="--out")
    # the files written: with several requirements each name gets ``.REQ`` before its suffix
    targets = {}
    for rid in entries:
        suffix = "" if len(entries) == 1 else f".{rid}"
        for opt, given in (("--out", out), ("--plot", plot)):
            if given is not None:
                p = Path(given)
                targets[(rid, opt)] = str(check_output_path(p.with_name(p.stem + suffix + p.suffix), what=opt))
    check_distinct({f"{opt} ({rid})": t for (rid, opt), t in targets.items()} | {"--replay": str(path)})
    by_id = {r.id: r for r in R.load_requirements()}
    ok = True
    for rid, entry in entries.items():
        rep = replay(entry, rid, source=str(path))
        msg = (f"{rid}: replayed the {rep.which}, robustness {_fmt(rep.robustness if rep.robustness > -1e308 else None)}"
               f" (recorded {_fmt(rep.recorded)}): " + ("agrees" if rep.agrees else f"DIFFERS by more than {REPLAY_TOL:g}"))
        if not rep.config_hash_matches:
            msg += "; the configuration hash differs from the recorded one (the shipped design changed?)"
        ok &= rep.agrees
        viol = R.violation(by_id[rid], rep.trace, rep.period, rep.windows)
        if viol["amount"] is not None and viol["amount"] > 0:
            msg += f"; violated by {viol['amount']:.4g} {viol['unit']}".rstrip()
            if viol["time_s"] is not None:
                msg += f" at t = {viol['time_s']:.3f} s of the monitored trace"
        wrote = []
        if out is not None:
            target = targets[(rid, "--out")]
            res = sim.ScenarioResult(f"falsify:{rid}", f"replay of {rid}'s {rep.which}",
                                     MappingProxyType(dict(rep.columns)))
            atomic_write_text(target, sim.csv_text(res))
            wrote.append(str(target))
        if plot is not None:
            target = targets[(rid, "--plot")]
            plot_replay(rep, by_id[rid].experiment, target, requirement=by_id[rid], violation=viol)
            wrote.append(str(target))
        print(msg + (f"; wrote {', '.join(wrote)}" if wrote else ""))
    return 0 if ok else 1
