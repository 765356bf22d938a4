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


def _check_out(path, suffixes, source) -> None:
    if path is not None and Path(path).suffix.lower() not in suffixes:
        raise ConfigError(f"expected a file ending in {' or '.join(suffixes)}, found {str(path)!r}", file=source)


def cmd_falsify(params: Params, ids: Sequence[str] = (), *, all_: bool = False, list_: bool = False,
                budget: int | None = None, seed: int = 0, out: str | None = None, plot: str | None = None,
                scheduler: str | None = None) -> int:
    """``windrower-verify falsify [REQ ...|--all] --budget N --seed S --out cex.json [--plot FIG]
    [--scheduler ADDR]``; ``--list`` names the requirements.  Exit 1 when a requested
    requirement is falsified, 0 when none is, 2 on bad input."""
    from .plot import check_figure_path, plot_search
    from .replay import write_counterexamples
    from .search import _check_int, describe, falsify, section_from
    if list_:
        return cmd_list()
    reqs = R.select(tuple(ids), all_)
    if out is None:
        raise ConfigError("--out FILE.json is required (the counterexamples, for simulate --replay)", file="falsify")
    _check_out(out, (".json",), "--out")
    if plot is not None:
        check_figure_path(plot)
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


def cmd_replay(path: str, out: str | None = None, plot: str | None = None) -> int:
    """``windrower-verify simulate --replay cex.json [--out FILE.csv] [--plot FIG]``.

    Replays every requirement of the file; with several, the CSV and figure names get
    ``.REQ`` before the suffix.  Exit 0 when every robustness agrees to 1e-9, 1 otherwise.
    """
    from .. import sim
    from .plot import check_figure_path, plot_replay
    from .replay import REPLAY_TOL, read_counterexamples, replay
    _check_out(out, (".csv",), "--out")
    if plot is not None:
        check_figure_path(plot)
    entries = read_counterexamples(path)
    by_id = {r.id: r for r in R.load_requirements()}
    ok = True
    for rid, entry in entries.items():
        rep = replay(entry, rid, source=str(path))
        suffix = "" if len(entries) == 1 else f".{rid}"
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
            p = Path(out)
            target = p.with_name(p.stem + suffix + p.suffix)
            res = sim.ScenarioResult(f"falsify:{rid}", f"replay of {rid}'s {rep.which}",
                                     MappingProxyType(dict(rep.columns)))
            sim.write_csv(res, target)
            wrote.append(str(target))
        if plot is not None:
            p = Path(plot)
            target = p.with_name(p.stem + suffix + p.suffix)
            plot_replay(rep, by_id[rid].experiment, target, requirement=by_id[rid], violation=viol)
            wrote.append(str(target))
        print(msg + (f"; wrote {', '.join(wrote)}" if wrote else ""))
    return 0 if ok else 1
