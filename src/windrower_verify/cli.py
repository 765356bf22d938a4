"""Command line: ``windrower-verify COMMAND ...``; ``main(argv) -> int``.

Parses and dispatches only; every computation lives in the analysis modules.
Exit codes: 0 done (gate: all checks passed), 1 gate check failed or inconclusive,
2 usage, configuration or input error (message names file, line, key; no traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .config import ConfigError, load_config

LOOPS = ("current", "cylinder", "velocity")


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # exit 2 with the message, through main's handler
        raise UsageError(f"{self.prog}: {message}")


def _add_config(p: argparse.ArgumentParser, positional: bool = False) -> None:
    if not positional:
        p.add_argument("--config", metavar="FILE", help="TOML file merged over the shipped paper design")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override one config key by its dotted name, e.g. current.kpi=12 (repeatable)")


def _add_falsify_budget(p: argparse.ArgumentParser) -> None:
    p.add_argument("--falsify-budget", metavar="N", type=int, default=None,
                   help="also search the reference cascade for violations of each requirement of "
                        "spec/requirements.toml (N simulations each, seed 0); the results get a falsification "
                        "section and the claims VEL-SIM and VEL-FIELD cite it")


def _falsify_budget(args) -> int | None:
    n = getattr(args, "falsify_budget", None)
    if n is not None and n < 1:
        raise UsageError(f"--falsify-budget must be a positive number of simulations, found {n}")
    return n


def _add_loop_options(p: argparse.ArgumentParser) -> None:
    """--branch, --region, --variant: their choices from the loop catalogue."""
    from . import catalogue
    variants = sorted({v for fam in catalogue.FAMILIES for v in catalogue.variants_of(fam)})
    p.add_argument("--branch", type=int, default=None, choices=tuple(catalogue.BRANCH_REGIONS),
                   help="cylinder loop only: the Fig. 9 branch (default 1)")
    p.add_argument("--region", choices=("A", "B"), default=None,
                   help="cylinder loop only: valve region 1A or 1B (default: the first the branch drives; "
                        "branch 2 drives 1A only, branch 3 1B only)")
    p.add_argument("--variant", choices=variants, default="paper",
                   help="the model: paper (as the paper analyses it, default); current: with_filter (the "
                        "anti-aliasing filter kept, the hardware); velocity: with_delay (the transport delay kept "
                        "exactly), whole_samples (rounded to whole samples); cylinder branch 1: eq5_as_printed")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="windrower-verify",
                 description="Stability and design verification of the Foster et al. (2005) windrower cascade controller.")
    from . import __version__
    ap.add_argument("--version", action="version", version=f"windrower-verify {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("analyze", help="run every analysis, print a summary, optionally write the results JSON")
    _add_config(p)
    p.add_argument("--json", metavar="PATH", help="write the results document")
    _add_falsify_budget(p)

    p = sub.add_parser("claims", help="the claims ledger as a table")
    _add_config(p)

    p = sub.add_parser("rlocus", help="one root-locus figure")
    p.add_argument("loop", choices=LOOPS)
    _add_loop_options(p)
    _add_config(p)
    p.add_argument("--out", metavar="FILE", required=True, help="figure path ending in .svg or .png")

    p = sub.add_parser("gate", help="the CI gate: stability and specs of a gain file (exit 1 when a check fails)")
    p.add_argument("file", nargs="?", metavar="FILE", help="gain file (TOML; partial files allowed)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override one config key by its dotted name (repeatable)")
    p.add_argument("--baseline", metavar="PATH", help="a results.json to compare every reported number with")
    p.add_argument("--policy", metavar="FILE", help="the gate's thresholds (a TOML file with a [specs] table only); "
                                                    "a gain file or --set may not set specs.*")
    p.add_argument("--junit", metavar="PATH", help="write JUnit XML, one testcase per check")
    p.add_argument("--summary", metavar="PATH", help="write a Markdown summary (also appended to $GITHUB_STEP_SUMMARY)")
    p.add_argument("--json", metavar="PATH", help="write the results document with its checks")
    _add_falsify_budget(p)

    p = sub.add_parser("report", help="the stability report: index.html, report.md, results.json, figures/")
    _add_config(p)
    _add_falsify_budget(p)
    p.add_argument("--out", metavar="DIR", default="reports", help="output folder (default: reports)")

    p = sub.add_parser("simulate", help="run the reference cascade implementation on a named scenario")
    p.add_argument("scenario", nargs="?", help="scenario name (see --list)")
    p.add_argument("--list", action="store_true", help="name the scenarios and exit")
    _add_config(p)
    p.add_argument("--out", metavar="FILE.csv", help="CSV of the run (t, signals; units in the README)")
    p.add_argument("--plot", metavar="FILE.png", help="paper-style figure (.png or .svg)")
    p.add_argument("--replay", metavar="FILE.json", help="replay the counterexamples of `falsify --out FILE.json`")

    p = sub.add_parser("falsify", help="search the reference cascade for violations of the paper's requirements (STL)")
    p.add_argument("requirements", nargs="*", metavar="REQ", help="requirement ids (see --list)")
    p.add_argument("--all", action="store_true", help="every requirement")
    p.add_argument("--list", action="store_true", help="name the requirements and exit")
    _add_config(p)
    p.add_argument("--budget", type=int, default=None, help="simulations per requirement (default: falsify.budget)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", metavar="FILE.json", help="the counterexamples (replay with simulate --replay)")
    p.add_argument("--plot", metavar="FIG", help="least robustness against simulations (.png or .svg)")
    p.add_argument("--scheduler", metavar="ADDR", default=None,
                   help="run on Dask: 'local' (a LocalCluster) or a scheduler address tcp://host:8786")

    p = sub.add_parser("montecarlo", help="Monte-Carlo robustness of the reference implementation")
    _add_config(p)
    p.add_argument("--runs", type=int, default=None, help="number of runs (default: montecarlo.runs)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", metavar="FILE.json", required=True, help="campaign summary (JSON)")
    p.add_argument("--plot", metavar="FIG", help="distributions with the spec limits (.png or .svg)")
    p.add_argument("--scheduler", metavar="ADDR", default=None,
                   help="run on Dask: 'local' (a LocalCluster) or a scheduler address tcp://host:8786")

    p = sub.add_parser("sweep", help="stability map over one or two config keys")
    p.add_argument("loop", help="current, cylinder or velocity (with --branch/--region/--variant), or a full loop "
                                "name such as cylinder.branch1.B or velocity.with_delay")
    p.add_argument("--grid", metavar="KEY=LO:HI:N", action="append", default=[], required=True,
                   help="a swept config key and its linear grid (give one or two)")
    _add_loop_options(p)
    _add_config(p)
    p.add_argument("--out", metavar="FILE", required=True, help=".npz or .json")
    p.add_argument("--plot", metavar="FIG", help="also draw the map with its exact bounds (.svg or .png)")
    return ap


def _params(args):
    return load_config(getattr(args, "config", None), tuple(getattr(args, "set", []) or ()))


# --------------------------------------------------------------------------- commands

def cmd_analyze(args) -> int:
    from .results import build_results, write_json
    from .summary import format_summary

    from .outputs import check_output_path
    if args.json:
        check_output_path(args.json, suffixes=(".json",), what="--json")
    params = _params(args)
    doc = build_results(params, progress=_progress(), falsify_budget=_falsify_budget(args))
    if args.json:
        write_json(doc, args.json)
    sys.stdout.write(format_summary(doc))
    if args.json:
        sys.stdout.write(f"\nresults written to {args.json}\n")
    return 0


def cmd_claims(args) -> int:
    from .claims import decide
    from .summary import format_claims

    params = _params(args)
    sys.stdout.write(format_claims(decide(params)))
    return 0


def cmd_rlocus(args) -> int:
    """One root-locus figure; the cylinder loop without ``--region`` draws every region the
    branch drives overlaid (Fig. 10: regions 1A and 1B)."""
    from . import catalogue
    from .analysis.rootlocus import loop_name, plot_root_loci, plot_root_locus

    from .outputs import atomic_path, check_output_path

    params = _params(args)
    out = check_output_path(args.out, suffixes=(".svg", ".png"), what="--out")
    try:
        name = loop_name(params, args.loop, branch=args.branch, region=args.region, variant=args.variant)
    except ValueError as exc:
        raise UsageError(f"rlocus: {exc}") from None
    entry = catalogue.get(name)
    sides = catalogue.BRANCH_REGIONS.get(entry.branch, ()) if entry.family == "cylinder" else ()
    if args.region is None and entry.variant is None and entry.base is None and len(sides) > 1:
        names = [f"cylinder.branch{entry.branch}.{s}" for s in sides]
        with atomic_path(out) as tmp:
            plot_root_loci(params, names, tmp)
        print(f"wrote {out} ({' and '.join(names)} overlaid)")
        return 0
    with atomic_path(out) as tmp:
        plot_root_locus(params, name, tmp)
    print(f"wrote {out} ({name})")
    return 0


# --------------------------------------------------------------------------- gate

def cmd_gate(args) -> int:
    """``windrower-verify gate [FILE] [--set K=V]... [--baseline PATH] [--junit PATH]
    [--summary PATH] [--json PATH]``: 0 every check passed, 1 otherwise; bad input raises
    ConfigError (exit 2 at the CLI)."""
    import time

    from .gate import load_baseline, run_gate
    from .gate.outputs import github_annotations, print_table, write_junit, write_results_json, write_summary

    from .outputs import check_output_path

    t0 = time.perf_counter()
    file = getattr(args, "file", None)
    sets = list(getattr(args, "set", None) or [])
    # the gain file under test cannot relax its own gate: thresholds come from the shipped
    # design or from --policy, and a gain file or --set that touches specs.* is rejected
    params = load_config(file, sets, allow_specs=False, policy=getattr(args, "policy", None))
    baseline = None
    if getattr(args, "baseline", None):
        baseline = load_baseline(args.baseline)
    suffixes = {"junit": None, "summary": None, "json": (".json",)}
    for opt in ("junit", "summary", "json"):
        target = getattr(args, opt, None)
        if target:
            check_output_path(target, suffixes=suffixes[opt], what=f"--{opt}")
    from .results import build_results
    # without a baseline the gate needs only what it checks (no claims ledger, no per-region
    # arguments, no LMI side studies); with one, every number for drift
    budget = _falsify_budget(args)
    results = build_results(params, scope="full" if baseline is not None else "gate", falsify_budget=budget)
    replay_file = None
    if budget is not None:
        from .falsify.replay import write_counterexamples
        replay_file = str(Path(getattr(args, "json", None) or "x").resolve().parent / "falsify-counterexamples.json")
        write_counterexamples(results["falsification"], replay_file, budget=budget, seed=0)
    res = run_gate(params, results=results, config_path=file, baseline=baseline, replay_file=replay_file)
    elapsed = time.perf_counter() - t0
    print_table(res)
    if getattr(args, "junit", None):
        write_junit(res, args.junit, elapsed=elapsed)
    if getattr(args, "summary", None):
        write_summary(res, args.summary)
    step = os.environ.get("GITHUB_STEP_SUMMARY")
    if step:
        try:
            write_summary(res, step, append=True)
        except OSError as exc:
            print(f"windrower-verify gate: cannot append to GITHUB_STEP_SUMMARY ({exc})", file=sys.stderr)
    if os.environ.get("GITHUB_ACTIONS"):
        for line in github_annotations(res):
            print(line)
    if getattr(args, "json", None):
        write_results_json(res, args.json)
    sys.stdout.flush()
    return res.exit_code


def gate_files(argv: Sequence[str] | None = None) -> int:
    """``python -m windrower_verify.gate FILE...`` (the pre-commit hook): the gate on each
    file; the exit code is the worst of the files' codes (2 for a bad file)."""
    import argparse

    files = list(sys.argv[1:] if argv is None else argv)
    if not files:
        sys.stderr.write("usage: python -m windrower_verify.gate FILE.toml [FILE.toml ...]\n")
        return 2
    worst = 0
    for f in files:
        print(f"== windrower-verify gate {f}")
        try:
            code = cmd_gate(argparse.Namespace(file=f, set=[], baseline=None, junit=None, summary=None, json=None))
        except ConfigError as exc:
            sys.stderr.write(f"error: {exc}\n")
            code = 2
        worst = max(worst, code)
    return worst





def cmd_report(args) -> int:
    from .report import cmd_report as run_report
    return run_report(_params(args), args.out, falsify_budget=_falsify_budget(args))


def cmd_simulate(args) -> int:
    from . import sim

    if args.replay:
        from .falsify import cmd_replay
        if args.scenario or args.list:
            raise UsageError("simulate: --replay takes no scenario name")
        return cmd_replay(args.replay, args.out, args.plot)
    if args.list:
        width = max(len(n) for n in sim.SCENARIOS)
        for name, what in sim.SCENARIOS.items():
            print(f"{name:{width}}  {what}")
        return 0
    if not args.scenario:
        raise UsageError("simulate: name a scenario (windrower-verify simulate --list names them)")
    if args.scenario not in sim.SCENARIOS:
        import difflib
        close = difflib.get_close_matches(args.scenario, list(sim.SCENARIOS), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise UsageError(f"simulate: unknown scenario {args.scenario!r}{hint}; known: {', '.join(sim.SCENARIOS)}")
    if not args.out:
        raise UsageError("simulate: --out FILE.csv is required")
    from .outputs import atomic_path, check_output_path
    check_output_path(args.out, suffixes=(".csv",), what="--out")
    if args.plot:
        check_output_path(args.plot, suffixes=(".png", ".svg"), what="--plot")
    params = _params(args)
    result = sim.run_scenario(params, args.scenario)
    with atomic_path(args.out) as tmp:
        sim.write_csv(result, tmp)
    msg = f"wrote {args.out}"
    if args.plot:
        with atomic_path(args.plot, what="--plot") as tmp:
            sim.plot_scenario(result, tmp)
        msg += f" and {args.plot}"
    print(msg)
    return 0


def cmd_montecarlo(args) -> int:
    from .analysis.montecarlo import cmd_montecarlo as run_campaign
    return run_campaign(_params(args), args.runs, args.seed, args.out, args.plot, args.scheduler)


def cmd_falsify(args) -> int:
    from .falsify import cmd_falsify as run_falsify, cmd_list
    if args.list:
        return cmd_list()
    return run_falsify(_params(args), args.requirements, all_=args.all, budget=args.budget, seed=args.seed,
                       out=args.out, plot=args.plot, scheduler=args.scheduler)


def cmd_sweep(args) -> int:
    from .analysis.rootlocus import loop_name
    from .analysis.sweep import cmd_sweep as run_sweep

    from .outputs import check_output_path
    check_output_path(args.out, suffixes=(".npz", ".json"), what="--out")
    if args.plot:
        check_output_path(args.plot, suffixes=(".png", ".svg"), what="--plot")
    params = _params(args)
    loop = args.loop
    if loop in LOOPS:
        try:
            loop = loop_name(params, loop, branch=args.branch, region=args.region, variant=args.variant)
        except ValueError as exc:
            raise UsageError(f"sweep: {exc}") from None
    return run_sweep(params, loop, args.grid, args.out, args.plot)


def _progress():
    """A progress callback on stderr when it is a terminal and CI is not set."""
    if os.environ.get("CI") or not sys.stderr.isatty():
        return None

    def say(msg: str) -> None:
        sys.stderr.write(f"\r\033[K... {msg}")
        sys.stderr.flush()
    return say


COMMANDS = {"analyze": cmd_analyze, "claims": cmd_claims, "rlocus": cmd_rlocus, "simulate": cmd_simulate,
            "gate": cmd_gate, "report": cmd_report, "montecarlo": cmd_montecarlo,
            "sweep": cmd_sweep, "falsify": cmd_falsify}


def main(argv: list[str] | None = None) -> int:
    import warnings
    from scipy.signal import BadCoefficients
    # python-control's ss->tf of the filter loop leaves a ~1e-17 leading numerator
    # coefficient; scipy's warning about it says nothing actionable to a user
    warnings.filterwarnings("ignore", category=BadCoefficients)
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    try:
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help, --version
            return int(exc.code or 0)
        from .outputs import exit_on_signals
        with exit_on_signals():
            return COMMANDS[args.command](args)
    except (ConfigError, UsageError) as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    except BrokenPipeError:  # pragma: no cover
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
