"""Command line: ``windrower-verify COMMAND ...``; ``main(argv) -> int``.

Parses and dispatches only; every computation lives in the analysis modules.
Exit codes: 0 done (gate: all checks passed), 1 gate check failed or inconclusive,
2 usage, configuration or input error (message names file, line, key; no traceback).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import textwrap
from pathlib import Path

from .config import ConfigError, load_config
from .progress import stage

LOOPS = ("current", "cylinder", "velocity")


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # exit 2 with the message, through main's handler
        raise UsageError(f"{self.prog}: {message}")


def _in_domain(option: str):
    """argparse ``type=``: the option's value checked against its declared domain
    (:data:`windrower_verify.config.domains.ARGUMENTS`)."""
    def parse(text: str):
        from .config import domains as D
        try:
            return D.check_argument(option, text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    parse.__name__ = option.lstrip("-").replace("-", "_")
    parse.domain_option = option          # the fuzz harness finds the option's domain here
    return parse


def _path_arg(text: str) -> str:
    """argparse ``type=`` of every file or directory option: a non-empty name (what it may
    be is checked by the command before any work: an input is read by
    :func:`~windrower_verify.config.read_input_text`, an output by :mod:`windrower_verify.outputs`)."""
    if not text or not text.strip():
        raise argparse.ArgumentTypeError("expected a path, found an empty string")
    if "\0" in text:
        raise argparse.ArgumentTypeError("expected a path, found a NUL character in it")
    if len(text) > 4096:
        raise argparse.ArgumentTypeError(f"expected a path of at most 4096 characters, found {len(text)}")
    return text


def _scheduler_arg(text: str) -> str:
    """argparse ``type=`` of ``--scheduler``: 'local' or an address, with the optional
    dependency installed (else the install hint)."""
    import importlib.util
    from .config import domains as D
    from .scaleout import ADDRESS_PREFIXES
    if text != "local" and not text.startswith(ADDRESS_PREFIXES):
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise argparse.ArgumentTypeError(f"expected 'local' or an address like 'tcp://host:8786', found {shown!r}")
    module, hint = D.OPTIONAL["--scheduler"]
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise argparse.ArgumentTypeError(f"needs the optional dependency {module!r}, which is not installed: {hint}")
    return text


_path_arg.path_option = True
_scheduler_arg.scheduler_option = True

_QUIET_HELP = "no progress on stderr (stage lines or the progress bar); stdout and the output files are unchanged"


def _sub(sub, name: str, *, help: str, description: str, examples: str) -> argparse.ArgumentParser:
    """A subcommand with its one-paragraph description and examples (``--help`` shows both)."""
    p = sub.add_parser(name, help=help, description=textwrap.fill(description, 79),
                       epilog="examples:\n" + textwrap.indent(textwrap.dedent(examples).strip("\n"), "  "),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    # --quiet also after the subcommand; SUPPRESS keeps the global one when it is not given here
    p.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help=_QUIET_HELP)
    return p


def _add_config(p: argparse.ArgumentParser, positional: bool = False) -> None:
    if not positional:
        p.add_argument("--config", metavar="FILE", type=_path_arg, help="TOML file merged over the shipped paper design")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override one config key by its dotted name, e.g. current.kpi=12 (repeatable)")


def _add_falsify_budget(p: argparse.ArgumentParser) -> None:
    p.add_argument("--falsify-budget", metavar="N", type=_in_domain("--falsify-budget"), default=None,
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
    variants = sorted({v for fam in catalogue.FAMILIES for v in catalogue.variants_of(fam)} | {"cascade"})
    p.add_argument("--branch", type=int, default=None, choices=tuple(catalogue.BRANCH_REGIONS),
                   help="cylinder loop only: the Fig. 9 branch (default 1)")
    p.add_argument("--region", choices=("A", "B"), default=None,
                   help="cylinder loop only: valve region 1A or 1B (default: the first the branch drives; "
                        "branch 2 drives 1A only, branch 3 1B only)")
    p.add_argument("--variant", choices=variants, default=None,
                   help="the model: paper (as the paper analyses it, default); " + "; ".join(
                       f"{fam}: {', '.join(v for v in catalogue.variants_of(fam) if v != 'paper')}"
                       for fam in catalogue.FAMILIES if len(catalogue.variants_of(fam)) > 1)
                   + " (with_filter: the anti-aliasing filter kept; with_delay: the transport delay kept "
                     "exactly; whole_samples: rounded to whole samples; eq5_as_printed: branch 1's zero with "
                     "Eq. 5's printed sign; cascade (rlocus): the gain's locus inside the lifted cascade beside "
                     "the loop's own)")


def _scheduler(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", metavar="ADDR", default=None, type=_scheduler_arg,
                   help="run on Dask: 'local' (a LocalCluster) or a scheduler address tcp://host:8786")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="windrower-verify",
                 description=textwrap.fill("Stability and design verification of the Foster et al. (2005) "
                                           "windrower cascade controller. Every command takes --quiet (before or "
                                           "after its name) to silence the progress on stderr.", 79),
                 epilog="examples:\n  windrower-verify analyze --json results.json\n"
                        "  windrower-verify COMMAND --help",
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    from .version import __version__
    ap.add_argument("--version", action="version", version=f"windrower-verify {__version__}",
                    help="print the package version and exit")
    ap.add_argument("-q", "--quiet", action="store_true", default=False, help=_QUIET_HELP)
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = _sub(sub, "analyze", help="run every analysis, print a summary, optionally write the results JSON",
             description="Run every analysis of the suite on the configuration (the shipped paper design, a "
                         "TOML file merged over it and --set overrides): the linear loops with their exact and "
                         "robust gain intervals, the valve regions, the switched-system LMI certificate, the "
                         "validation runs of the reference implementation, the Monte-Carlo campaign and the "
                         "claims ledger. A readable summary goes to stdout; --json writes the results document. "
                         "Progress goes to stderr (timestamped stage lines when stderr is not a terminal).",
             examples="""
                 windrower-verify analyze
                 windrower-verify analyze --set current.kpi=12 --json results.json
                 windrower-verify analyze --config gains.toml --falsify-budget 50 --json results.json
             """)
    _add_config(p)
    p.add_argument("--json", metavar="PATH", type=_path_arg, help="write the results document (JSON, sorted keys, same bytes "
                                                  "for the same inputs)")
    _add_falsify_budget(p)
    _add_sensitivity(p)
    _add_cache(p)

    p = _sub(sub, "claims", help="the claims ledger as a table",
             description="Decide every claim of spec/claims.toml (the paper's printed statements checked against "
                         "the suite's reconstruction) and print the ledger: id, verdict, the computed value and a "
                         "note, worst verdicts first, wrapped at word boundaries.",
             examples="""
                 windrower-verify claims
                 windrower-verify claims --set cylinder.branch1.zero=-0.6
             """)
    _add_config(p)

    p = _sub(sub, "rlocus", help="one root-locus figure",
             description="Draw the root locus of one linear loop in the style of Figs. 5 and 10. LOOP is a loop "
                         "family; --branch and --region choose the cylinder loop's branch and valve side, and "
                         "--variant a fuller model or another reading. An option that does not apply to the "
                         "chosen loop is an error (exit 2) that names what does apply.",
             examples="""
                 windrower-verify rlocus current --out current.svg
                 windrower-verify rlocus cylinder --branch 3 --out branch3.png
                 windrower-verify rlocus velocity --variant with_delay --out velocity-delay.svg
             """)
    p.add_argument("loop", choices=LOOPS, help="the loop family: current, cylinder or velocity")
    _add_loop_options(p)
    _add_config(p)
    p.add_argument("--out", metavar="FILE", required=True, type=_path_arg, help="figure path ending in .svg, .png or .pdf")

    p = _sub(sub, "gate", help="the CI gate: stability and specs of a gain file (exit 1 when a check fails)",
             description="Check a gain file (TOML; partial files allowed, --set adds overrides) against "
                         "stability, robust stability, margins and the performance specs. Thresholds come from "
                         "the shipped design or from --policy; a gain file may not relax them. Exit 0 when every "
                         "check passes, 1 when one fails or is inconclusive, 2 on bad input. A baseline results "
                         "document adds drift checks on every reported number.",
             examples="""
                 windrower-verify gate gains.toml
                 windrower-verify gate --set cylinder.branch1.kcp=40 --junit gate.xml --summary gate.md
                 windrower-verify gate gains.toml --baseline reports/results.json --json checked.json
             """)
    p.add_argument("file", nargs="?", metavar="FILE", type=_path_arg, help="gain file (TOML; partial files allowed)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override one config key by its dotted name (repeatable)")
    p.add_argument("--baseline", metavar="PATH", type=_path_arg, help="a results.json to compare every reported number with")
    p.add_argument("--policy", metavar="FILE", type=_path_arg,
                   help="the gate's thresholds (a [specs] table) and accepted deviations ([[waiver]]: check, limit, "
                        "reason); replaces the shipped policy (spec/policy.toml); a gain file or --set may set neither")
    p.add_argument("--junit", metavar="PATH", type=_path_arg, help="write JUnit XML, one testcase per check")
    p.add_argument("--summary", metavar="PATH", type=_path_arg, help="write a Markdown summary (also appended to $GITHUB_STEP_SUMMARY)")
    p.add_argument("--json", metavar="PATH", type=_path_arg,
                   help="write the results document with its checks (with --falsify-budget also the "
                        "counterexamples, to PATH's name ending in .counterexamples.json instead of .json)")
    _add_falsify_budget(p)
    _add_cache(p)

    p = _sub(sub, "report", help="the stability report: index.html, report.md, results.json, figures/",
             description="Build the results document (every analysis, once), run the gate's checks over it and "
                         "write the report drawn from it: DIR/index.html (one self-contained file), "
                         "DIR/report.md, DIR/results.json and DIR/figures/. The folder is replaced whole, so an "
                         "interrupted run leaves the previous report.",
             examples="""
                 windrower-verify report --out reports --sensitivity reports/sensitivity.json
                 windrower-verify report --config gains.toml --out /tmp/report --quiet
             """)
    _add_config(p)
    _add_falsify_budget(p)
    _add_sensitivity(p)
    _add_falsification(p)
    _add_cache(p)
    p.add_argument("--out", metavar="DIR", default="reports", type=_path_arg, help="output folder (default: reports)")
    p.add_argument("--paper", choices=("a4", "letter"), default="a4",
                   help="the printed page size of index.html (default: a4)")

    from .sim import SCENARIOS
    p = _sub(sub, "simulate", help="run the reference cascade implementation on a named scenario",
             description="Run the reference implementation of the cascade (the controller as the embedded "
                         "modules run it, with the valve, cylinder, drivetrain and terrain) on a named scenario "
                         "and write its signals as CSV, optionally a paper-style figure. The scenario "
                         "montecarlo-run replays one run of a Monte-Carlo campaign from the --set list the "
                         "campaign records for it and prints its metrics. --replay replays the counterexamples "
                         "of falsify.",
             examples="""
                 windrower-verify simulate --list
                 windrower-verify simulate velocity-step --out step.csv --plot step.png
                 windrower-verify simulate montecarlo-run --set montecarlo.run.terrain_scale=0.5 --out run.csv
                 windrower-verify simulate --replay cex.json --requirement VEL-SSE --out cex.csv
             """)
    p.add_argument("scenario", nargs="?", help="scenario name: " + ", ".join(SCENARIOS) + ", montecarlo-run "
                                               "(see --list)")
    p.add_argument("--list", action="store_true", help="name the scenarios and exit")
    _add_config(p)
    p.add_argument("--out", metavar="FILE.csv", type=_path_arg, help="CSV of the run (t, signals; their units: docs/howto/simulate.rst)")
    p.add_argument("--plot", metavar="FILE.png", type=_path_arg, help="paper-style figure (.png or .svg)")
    p.add_argument("--replay", metavar="FILE.json", type=_path_arg, help="replay the counterexamples of `falsify --out FILE.json`")
    p.add_argument("--requirement", metavar="REQ", help="with --replay: replay only this requirement of the file")
    p.add_argument("--each", action="store_true", help="with --replay of several requirements: one --out and "
                                                       "--plot file per requirement (FILE.REQ.csv)")

    p = _sub(sub, "falsify", help="search the reference cascade for violations of the paper's requirements (STL)",
             description="Search the inputs of the reference cascade (steps, terrain, plant parameters within "
                         "their declared ranges) for violations of the paper's requirements written in signal "
                         "temporal logic: CMA-ES after a uniform warm-up, beside uniform random sampling with the "
                         "same budget. The counterexamples go to --out and replay with simulate --replay.",
             examples="""
                 windrower-verify falsify --list
                 windrower-verify falsify --all --budget 300 --seed 0 --out cex.json --plot cex.png
                 windrower-verify falsify VEL-OVERSHOOT --budget 50 --out cex.json --scheduler local
             """)
    p.add_argument("requirements", nargs="*", metavar="REQ", help="requirement ids (see --list)")
    p.add_argument("--all", action="store_true", help="every requirement")
    p.add_argument("--list", action="store_true", help="name the requirements and exit")
    _add_config(p)
    p.add_argument("--budget", metavar="N", type=_in_domain("--budget"), default=None,
                   help="simulations per requirement (default: falsify.budget)")
    p.add_argument("--seed", metavar="S", type=_in_domain("--seed"), default=None, help="random seed (default 0)")
    p.add_argument("--out", metavar="FILE.json", type=_path_arg, help="the counterexamples (replay with simulate --replay)")
    p.add_argument("--plot", metavar="FIG", type=_path_arg, help="least robustness against simulations (.png or .svg)")
    _scheduler(p)

    p = _sub(sub, "montecarlo", help="Monte-Carlo robustness of the reference implementation",
             description="Draw many plants about the configured one (plant gains, cracking currents, areas, the "
                         "delay, the terrain's amplitude; uniform within the configured ranges) and run the "
                         "reference cascade on each: the Fig. 15 velocity step and the closed-loop field path. "
                         "Writes percentiles, the fraction of runs meeting each spec and the worst runs, each "
                         "with the simulate command line that replays it.",
             examples="""
                 windrower-verify montecarlo --runs 256 --seed 0 --out mc.json --plot mc.png
                 windrower-verify montecarlo --runs 4096 --out mc.json --scheduler local
             """)
    _add_config(p)
    p.add_argument("--runs", metavar="N", type=_in_domain("--runs"), default=None, help="number of runs (default: montecarlo.runs)")
    p.add_argument("--seed", metavar="S", type=_in_domain("--seed"), default=0, help="random seed (default 0)")
    p.add_argument("--out", metavar="FILE.json", required=True, type=_path_arg, help="campaign summary (JSON)")
    p.add_argument("--plot", metavar="FIG", type=_path_arg, help="distributions with the spec limits (.png or .svg)")
    _scheduler(p)

    p = _sub(sub, "sweep", help="stability map over one or two config keys",
             description="Map the stability of one linear loop over a linear grid of one or two config keys "
                         "(vectorised Jury / Schur-Cohn tests, the spectral radius at every point) and write "
                         "the map as .npz or .json, optionally drawn with its exact bounds. LOOP is a family "
                         "(with --branch/--region/--variant) or a full loop name; an option that does not "
                         "apply to the loop is an error.",
             examples="""
                 windrower-verify sweep current --grid current.kpi=0:40:400 --out current.npz
                 windrower-verify sweep velocity --variant with_delay --grid velocity.kp=0.01:0.5:200 --grid velocity.delay=0:0.4:100 --out map.npz --plot map.png
                 windrower-verify sweep cylinder.branch1.B --grid cylinder.branch1.kcp=0:900:300 --out b1.json
             """)
    p.add_argument("loop", help="current, cylinder or velocity (with --branch/--region/--variant), or a full loop "
                                "name such as cylinder.branch1.B or velocity.with_delay")
    p.add_argument("--grid", metavar="KEY=LO:HI:N", action="append", default=[], required=True,
                   help="a swept config key and its linear grid (give one or two)")
    _add_loop_options(p)
    _add_config(p)
    p.add_argument("--out", metavar="FILE", required=True, type=_path_arg, help=".npz or .json")
    p.add_argument("--plot", metavar="FIG", type=_path_arg, help="also draw the map with its exact bounds (.svg or .png)")

    p = _sub(sub, "sensitivity", help="which claim verdicts and gate checks flip when an assumption moves",
             description="Move each assumption of the [assumptions] tables (a value the paper does not print), "
                         "one at a time, to the ends of its stated range (spec/sensitivity.toml: +/-20 % by "
                         "default), decide the claims ledger and the gate checks there, and bracket by bisection "
                         "the value at which each flipped item flips. The table goes to stdout; --out writes it "
                         "as JSON for `report --sensitivity FILE`. The whole study decides about 250 "
                         "configurations: use --scheduler local to spread them over this machine's cores.",
             examples="""
                 windrower-verify sensitivity --scheduler local --out reports/sensitivity.json
                 windrower-verify sensitivity --key current.plant_gain --key specs.model
             """)
    _add_config(p)
    p.add_argument("--out", metavar="FILE.json", type=_path_arg, help="write the sensitivity document (JSON)")
    p.add_argument("--key", metavar="KEY", action="append", default=None,
                   help="perturb only this assumption (repeatable; default: every assumption)")
    _scheduler(p)
    _add_cache(p)

    p = _sub(sub, "certify", help="re-check every certificate of a results document (exit 1 when one fails)",
             description="Re-verify, from the document alone, every certificate a results document carries "
                         "(the stability intervals' polynomials, enclosures and Schur-Cohn points, the "
                         "switched-system LMI's rational P), with the small checker windrower_verify.certcheck, "
                         "which imports none of the analyses. Exit 0 when every certificate holds, 1 when one "
                         "fails or the document has none (each failure named by its check and JSON path), 2 "
                         "when the file cannot be read.",
             examples="""
                 windrower-verify certify reports/results.json
             """)
    p.add_argument("file", metavar="FILE.json", help="a results document (analyze --out, report)")
    return ap


def _add_falsification(p: argparse.ArgumentParser) -> None:
    p.add_argument("--falsification", metavar="FILE.json", default=None, type=_path_arg,
                   help="put a `falsify --out` file into the results as its falsification section (the claims "
                        "cite it, the gate checks it, the report shows it and keeps the file); not with "
                        "--falsify-budget")


def _add_sensitivity(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sensitivity", metavar="FILE.json", default=None, type=_path_arg,
                   help="put a `sensitivity --out` document into the results (the report shows its table; "
                        "it is marked stale when computed for another configuration)")


def _add_cache(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--cache-dir", metavar="DIR", default=None, type=_path_arg,
                   help="keep each analysis step's result here, keyed by the config keys it read, the code and "
                        "the environment (default: $WINDROWER_VERIFY_CACHE_DIR, else the user cache directory, "
                        "~/.cache/windrower_verify); a step whose keys kept their values is not computed again")
    g.add_argument("--no-cache", action="store_true", help="compute every step (and keep nothing)")


def _cache(args):
    """The step cache the options ask for (None: none); ``WINDROWER_VERIFY_CACHE=off`` switches
    the default off (the tests do)."""
    import os
    if getattr(args, "no_cache", False):
        return None
    directory = getattr(args, "cache_dir", None)
    if directory is None and os.environ.get("WINDROWER_VERIFY_CACHE", "").lower() in ("off", "0", "no", "false"):
        return None
    from .cache import StepCache
    if directory is not None:
        d = Path(directory)
        shown = directory if len(directory) <= 200 else directory[:197] + "..."
        try:
            if d.exists() and not d.is_dir():
                raise UsageError(f"--cache-dir {shown}: not a directory")
            if not d.exists() and not d.parent.is_dir():
                raise UsageError(f"--cache-dir {shown}: its parent directory does not exist")
        except OSError as exc:   # e.g. a name too long for the file system (issue 26's fuzz harness)
            raise UsageError(f"--cache-dir {shown}: {exc.strerror or type(exc).__name__}") from None
    return StepCache(directory)


def _params(args):
    params = load_config(getattr(args, "config", None), tuple(getattr(args, "set", []) or ()))
    _check_key_use(params, args)
    _check_work(params, args)
    return params


def _check_work(params, args) -> None:
    """``--runs``, ``--budget``, ``--falsify-budget`` against MAX_CAMPAIGN_STEPS with the
    configuration's run lengths (config.domains.check_work_arguments), before any work."""
    from .config.domains import check_work_arguments
    check_work_arguments(params.get_path, {"--runs": getattr(args, "runs", None),
                                           "--budget": getattr(args, "budget", None),
                                           "--falsify-budget": getattr(args, "falsify_budget", None)})


def _refuse(command: str, args, options: dict, because: str) -> None:
    """UsageError naming every option of ``options`` (``{"--out": value}``) that was given
    although it does not apply ``because``."""
    given = [name for name, value in options.items() if value not in (None, False, [], ())]
    if given:
        raise UsageError(f"{command}: {', '.join(given)} {'does' if len(given) == 1 else 'do'} not apply {because}")


def _loop_name(command: str, params, args) -> str:
    """The catalogue loop of LOOP, --branch, --region, --variant (catalogue.choose), or a
    UsageError saying which of them apply."""
    from . import catalogue
    if args.loop not in catalogue.FAMILIES and args.variant is not None:
        raise UsageError(f"{command}: {args.loop!r} is a full loop name: --branch, --region and --variant do not "
                         f"apply (a family such as {args.loop.split('.', 1)[0]!r} takes them)")
    try:
        return catalogue.choose(args.loop, branch=args.branch, region=args.region,
                                variant=args.variant or "paper").name
    except ValueError as exc:
        raise UsageError(f"{command}: {exc}") from None


# --------------------------------------------------------------------------- commands

def cmd_analyze(args) -> int:
    from .outputs import check_output_path
    if args.json:
        check_output_path(args.json, suffixes=(".json",), what="--json")
    params = _params(args)
    if args.sensitivity:  # read and checked before the work, not after
        from .sensitivity import load_sensitivity
        load_sensitivity(args.sensitivity)
    from .results import build_results, write_json   # after every usage check
    from .summary import format_summary
    doc = build_results(params, progress=stage, falsify_budget=_falsify_budget(args), cache=_cache(args))
    if args.sensitivity:
        from .sensitivity import attach
        doc = attach(doc, args.sensitivity)
    if args.json:
        stage(f"writing {args.json}")
        write_json(doc, args.json)
    stage("done")
    sys.stdout.write(format_summary(doc))
    if args.json:
        sys.stdout.write(f"\nresults written to {args.json}\n")
    return 0


def cmd_claims(args) -> int:
    params = _params(args)
    from .claims import decide   # after every usage check
    from .summary import format_claims
    sys.stdout.write(format_claims(decide(params)))
    return 0


def cmd_rlocus(args) -> int:
    """One root-locus figure; the cylinder loop without ``--region`` draws every region the
    branch drives overlaid (Fig. 10: regions 1A and 1B)."""
    from . import catalogue

    from .outputs import atomic_path, check_output_path

    params = _params(args)
    out = check_output_path(args.out, suffixes=(".svg", ".png", ".pdf"), what="--out")
    if args.variant == "cascade":
        from .analysis.rootlocus import cascade_loop_name, cascade_pair
        from .figures.rootlocus import plot_cascade_pair
        try:
            name = cascade_loop_name(args.loop, branch=args.branch, region=args.region)
        except ValueError as exc:
            raise UsageError(f"rlocus: {exc}") from None
        with atomic_path(out) as tmp:
            plot_cascade_pair(*cascade_pair(params, name), tmp)
        print(f"wrote {out} ({name} inside the cascade, beside the loop alone)")
        return 0
    name = _loop_name("rlocus", params, args)
    from .analysis.rootlocus import locus   # after every usage check
    from .figures.rootlocus import plot_locus, plot_overlay
    entry = catalogue.get(name)
    sides = catalogue.BRANCH_REGIONS.get(entry.branch, ()) if entry.family == "cylinder" else ()
    if args.region is None and entry.variant is None and entry.base is None and len(sides) > 1:
        names = [f"cylinder.branch{entry.branch}.{s}" for s in sides]
        with atomic_path(out) as tmp:
            plot_overlay([locus(params, n) for n in names], tmp)
        print(f"wrote {out} ({' and '.join(names)} overlaid)")
        return 0
    with atomic_path(out) as tmp:
        plot_locus(locus(params, name), tmp)
    print(f"wrote {out} ({name})")
    return 0


# --------------------------------------------------------------------------- gate

def cmd_gate(args) -> int:
    """``windrower-verify gate [FILE] [--set K=V]... [--baseline PATH] [--junit PATH]
    [--summary PATH] [--json PATH]``: 0 every check passed, 1 otherwise; bad input raises
    ConfigError (exit 2 at the CLI)."""
    import time

    from .gate import load_baseline, run_gate
    from .gate.outputs import github_annotations, junit_xml, print_table, summary_markdown

    from .outputs import append_text, atomic_write_many, check_append_path

    t0 = time.perf_counter()
    file = getattr(args, "file", None)
    sets = list(getattr(args, "set", None) or [])
    # the gain file under test cannot relax its own gate: thresholds come from the shipped
    # design or from --policy, and a gain file or --set that touches specs.* is rejected
    params = load_config(file, sets, allow_specs=False, policy=getattr(args, "policy", None))
    from .gate.waivers import load_waivers
    waivers = load_waivers(getattr(args, "policy", None))   # the shipped policy's without --policy
    _check_key_use(params, args)
    _check_work(params, args)
    baseline = None
    if getattr(args, "baseline", None) is not None:
        baseline = load_baseline(args.baseline)
    outs = _gate_outputs(args)
    step = os.environ.get("GITHUB_STEP_SUMMARY")
    if step is not None:
        check_append_path(step, what="$GITHUB_STEP_SUMMARY")
    from .results import build_results
    # without a baseline the gate needs only what it checks (no claims ledger, no per-region
    # arguments, no LMI side studies); with one, every number for drift
    budget = _falsify_budget(args)
    stage("results " + ("(every analysis, for the baseline)" if baseline is not None else "(what the gate checks)"))
    results = build_results(params, scope="full" if baseline is not None else "gate", falsify_budget=budget,
                            progress=stage, cache=_cache(args), waivers=waivers)
    replay_file = outs.get("counterexamples")
    stage("gate checks")
    res = run_gate(params, results=results, config_path=file, baseline=baseline, replay_file=replay_file,
                   waivers=waivers)
    elapsed = time.perf_counter() - t0
    stage("done")
    print_table(res)
    # every output or none (a full disk leaves the previous files, not a mix)
    files = []
    if outs.get("junit") is not None:
        files.append((outs["junit"], junit_xml(res, elapsed=elapsed), "--junit"))
    if outs.get("summary") is not None:
        files.append((outs["summary"], summary_markdown(res).encode("utf-8"), "--summary"))
    if outs.get("json") is not None:
        from .results import dumps
        files.append((outs["json"], dumps(res.results_with_checks()).encode("utf-8"), "--json"))
    if replay_file is not None:
        from .falsify.replay import counterexamples_text
        files.append((replay_file, counterexamples_text(results["falsification"], budget=budget, seed=0).encode(),
                      "--json (its counterexamples file)"))
    atomic_write_many(files)
    if step is not None:
        try:
            append_text(step, summary_markdown(res), what="$GITHUB_STEP_SUMMARY")
        except ConfigError as exc:
            print(f"windrower-verify gate: {_one_line(str(exc))}", file=sys.stderr)
    if os.environ.get("GITHUB_ACTIONS"):
        for line in github_annotations(res):
            print(line)
    sys.stdout.flush()
    return res.exit_code


#: The file ``gate --falsify-budget N --json PATH`` writes the counterexamples to, beside
#: PATH: ``PATH`` without ``.json`` + this suffix (without ``--json`` none is written).
COUNTEREXAMPLES_SUFFIX = ".counterexamples.json"


def _gate_outputs(args) -> dict:
    """The gate's output files, checked before any work: ``{"junit", "summary", "json",
    "counterexamples"}`` -> path (absent when not asked for)."""
    from .outputs import check_distinct, check_output_path
    suffixes = {"junit": None, "summary": None, "json": (".json",)}
    outs = {}
    for opt in ("junit", "summary", "json"):
        target = getattr(args, opt, None)
        if target is not None:
            outs[opt] = str(check_output_path(target, suffixes=suffixes[opt], what=f"--{opt}"))
    if getattr(args, "falsify_budget", None) is not None and "json" in outs:
        j = outs["json"]
        cex = j[:-len(".json")] + COUNTEREXAMPLES_SUFFIX
        outs["counterexamples"] = str(check_output_path(cex, what="--json (its counterexamples file)"))
    names = {"junit": "--junit", "summary": "--summary", "json": "--json",
             "counterexamples": "--json (its counterexamples file)"}
    step = os.environ.get("GITHUB_STEP_SUMMARY")
    check_distinct({**{names[k]: v for k, v in outs.items()}, "$GITHUB_STEP_SUMMARY": step or None})
    return outs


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
    if args.falsification is not None and _falsify_budget(args) is not None:
        raise UsageError("report: --falsification FILE and --falsify-budget N both give the falsification "
                         "section; choose one")
    inputs = None
    if getattr(args, "config", None) or getattr(args, "set", None):  # the title block names them
        inputs = {"config_file": str(args.config) if args.config else None, "overrides": list(args.set or ())}
    return run_report(_params(args), args.out, falsify_budget=_falsify_budget(args), sensitivity=args.sensitivity,
                      falsification=args.falsification, paper=args.paper, inputs=inputs, cache=_cache(args))


def cmd_sensitivity(args) -> int:
    from .sensitivity import cmd_sensitivity as run_sensitivity
    return run_sensitivity(getattr(args, "config", None), tuple(args.set or ()), args.out, args.scheduler,
                           keys=args.key, progress=stage, cache=_cache(args))


def _scenarios() -> dict:
    """The scenarios of ``simulate``: the reference implementation's, then the replay of one
    Monte-Carlo run (which lives with the campaign, not in the implementation)."""
    from . import sim
    from .analysis.montecarlo import REPLAY_SCENARIO
    return {**sim.SCENARIOS, REPLAY_SCENARIO: (
        "One run of a Monte-Carlo campaign (montecarlo): the Fig. 15 step from rest, then the closed-loop "
        "field path; the --set list a campaign records for a worst run replays it; prints the run's metrics.")}


#: Config tables that only one command reads: {prefix: (the command that reads it, its scenario)}.
_ONE_COMMAND_KEYS = {"montecarlo.run.": ("simulate", "montecarlo-run")}


def _check_key_use(params, args) -> None:
    """A --set or config value of a key the chosen command does not read is an error."""
    from .config import default_params
    shipped = default_params()
    from .config.shipped import flatten
    flat_now, flat_ship = flatten(params.to_dict()), flatten(shipped.to_dict())
    for prefix, (command, scenario) in _ONE_COMMAND_KEYS.items():
        used_by = getattr(args, "command", "gate")
        if used_by == command and getattr(args, "scenario", None) == scenario:
            continue
        changed = sorted(k for k in flat_now if k.startswith(prefix) and flat_now[k] != flat_ship.get(k))
        if changed:
            raise UsageError(f"{used_by}: {', '.join(changed)} "
                             f"{'is' if len(changed) == 1 else 'are'} read by `windrower-verify {command} "
                             f"{scenario}` only; leave {'it' if len(changed) == 1 else 'them'} unset here")


def cmd_simulate(args) -> int:
    from . import sim

    if args.replay:
        from .falsify import cmd_replay
        if args.scenario or args.list:
            raise UsageError("simulate: --replay takes no scenario name and no --list")
        _refuse("simulate", args, {"--config": args.config, "--set": args.set},
                "to --replay (the file records the configuration it replays)")
        stage(f"replaying {args.replay}")
        return cmd_replay(args.replay, args.out, args.plot, requirement=args.requirement, each=args.each)
    _refuse("simulate", args, {"--requirement": args.requirement, "--each": args.each}, "without --replay")
    scenarios = _scenarios()
    if args.list:
        if args.scenario:
            raise UsageError("simulate: --list takes no scenario name")
        _refuse("simulate", args, {"--config": args.config, "--set": args.set, "--out": args.out,
                                   "--plot": args.plot}, "to --list")
        width = max(len(n) for n in scenarios)
        for name, what in scenarios.items():
            print(f"{name:{width}}  {what}")
        return 0
    if not args.scenario:
        raise UsageError("simulate: name a scenario (windrower-verify simulate --list names them)")
    if args.scenario not in scenarios:
        import difflib
        close = difflib.get_close_matches(args.scenario, list(scenarios), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise UsageError(f"simulate: unknown scenario {args.scenario!r}{hint}; known: {', '.join(scenarios)}")
    replay = args.scenario not in sim.SCENARIOS
    if replay and args.plot:
        raise UsageError(f"simulate: --plot does not apply to {args.scenario} (its metrics are printed; "
                         "--out writes its signals)")
    if not args.out:
        raise UsageError("simulate: --out FILE.csv is required")
    from .outputs import atomic_path, atomic_write_text, check_distinct, check_output_path
    check_output_path(args.out, suffixes=(".csv",), what="--out")
    if args.plot is not None:
        check_output_path(args.plot, suffixes=(".png", ".svg"), what="--plot")
    check_distinct({"--out": args.out, "--plot": args.plot})
    params = _params(args)
    stage(f"running {args.scenario}")
    if replay:
        return _simulate_montecarlo_run(params, args.out)
    result = sim.run_scenario(params, args.scenario)
    stage(f"writing {args.out}")
    atomic_write_text(args.out, sim.csv_text(result))
    msg = f"wrote {args.out}"
    if args.plot:
        from .figures.scenarios import plot_scenario
        with atomic_path(args.plot, what="--plot") as tmp:
            plot_scenario(result, tmp)
        msg += f" and {args.plot}"
    print(msg)
    return 0


def _simulate_montecarlo_run(params, out: str) -> int:
    """``simulate montecarlo-run``: the run's metrics (``repr``, to compare with the
    campaign's record) and its signals: ``phase`` 1 the step, 2 the field path."""
    from types import MappingProxyType

    import numpy as np

    from . import sim
    from .analysis.montecarlo import REPLAY_SCENARIO, replay_run
    from .outputs import atomic_write_text
    run = replay_run(params)
    cols = {"phase": [], "t": [], "v_ref": [], "v": []}
    for phase, key in ((1, "step"), (2, "field")):
        t, v, ref = run["signals"][key]
        cols["phase"].append(np.full(len(t), phase))
        cols["t"].append(t)
        cols["v_ref"].append(ref[:len(t)])
        cols["v"].append(v[0])
    res = sim.ScenarioResult(REPLAY_SCENARIO, _scenarios()[REPLAY_SCENARIO],
                             MappingProxyType({k: np.concatenate(v) for k, v in cols.items()}))
    stage(f"writing {out}")
    atomic_write_text(out, sim.csv_text(res, int_columns=("phase",)))
    for m, v in run["metrics"].items():
        print(f"{m} = {v!r}")
    print(f"wrote {out}")
    return 0


def cmd_montecarlo(args) -> int:
    base = ([f"--config {_shell(args.config)}"] if args.config else []) + [f"--set {_shell(s)}" for s in args.set]
    return run_montecarlo(_params(args), args.runs, args.seed, args.out, args.plot, args.scheduler,
                          replay_prefix=" ".join(base))


def run_montecarlo(params, runs: int | None, seed: int, out: str, plot: str | None,
                   scheduler: str | None, replay_prefix: str = "") -> int:
    """``windrower-verify montecarlo [--runs N] [--seed S] --out F.json [--plot F.png|.svg] [--scheduler ADDR]``.

    Writes the campaign's ``CampaignResult.to_dict`` as JSON with sorted keys and prints,
    for the worst run of each spec, the ``simulate`` command line that replays it.

    Parameters
    ----------
    params : Params
        The configuration.
    runs : int or None
        The number of runs; None takes ``montecarlo.runs``.
    seed : int
        The seed of the draws.
    out : str
        The campaign document, ``.json``.
    plot : str or None
        The figure, ``.svg`` or ``.png``.
    scheduler : str or None
        ``"local"`` or a Dask scheduler's address; None runs in this process.
    replay_prefix : str
        The campaign's own ``--config``/``--set``, put before each run's in the replay lines.

    Returns
    -------
    int
        The exit code, 0.
    """
    import json

    from .analysis import montecarlo as mc
    from .outputs import atomic_write_text, check_distinct, check_output_path
    n = mc.check_int("--runs", params.montecarlo.runs if runs is None else runs, 1)
    s = mc.check_int("--seed", seed, 0)
    check_output_path(out, suffixes=(".json",), what="--out")
    if plot is not None:
        check_output_path(plot, suffixes=(".svg", ".png"), what="--plot")
    check_distinct({"--out": out, "--plot": plot})
    if scheduler is not None and not isinstance(scheduler, str):
        raise ConfigError(f"expected a scheduler address, found {scheduler!r}", file="--scheduler")
    if scheduler is not None and scheduler != "local" and not scheduler.startswith(
            ("tcp://", "tls://", "inproc://", "ws://", "wss://")):
        raise ConfigError(f"expected 'local' or an address like 'tcp://host:8786', found {scheduler!r}",
                          file="--scheduler")
    mc.check_ranges(params)
    result = mc.campaign(params, n, seed=s, scheduler=scheduler)
    stage(f"writing {out}")
    text = json.dumps(result.to_dict(), sort_keys=True, indent=1, allow_nan=False)
    atomic_write_text(out, text + "\n", what="--out")
    if plot is not None:
        from .figures.montecarlo import plot_campaign
        plot_campaign(result, plot)
    frac = result.fraction_meeting()
    for spec_name in mc.SPECS:
        (w,) = result.worst(spec_name, 1)
        print(f"worst {spec_name}: run {w['run']}, {spec_name} = {'inf' if w['value'] is None else repr(w['value'])}"
              f"; replay: {mc.replay_command(result.params, w['run'], replay_prefix)}")
    print(f"montecarlo: {n} runs (seed {s}); meeting the specs: "
          + ", ".join(f"{k} {frac[k]:.1%}" for k in mc.SPECS) + f", all {frac['all']:.1%}; wrote {out}"
          + (f" and {plot}" if plot else ""))
    return 0


def _shell(word: str) -> str:
    import shlex
    return shlex.quote(str(word))


def cmd_falsify(args) -> int:
    from .falsify import cmd_falsify as run_falsify, cmd_list
    if args.list:
        _refuse("falsify", args, {"REQ": args.requirements, "--all": args.all, "--config": args.config,
                                  "--set": args.set, "--budget": args.budget, "--seed": args.seed,
                                  "--out": args.out, "--plot": args.plot, "--scheduler": args.scheduler},
                "to --list (it only names the requirements)")
        return cmd_list()
    if args.all and args.requirements:
        raise UsageError("falsify: give requirement ids or --all, not both")
    return run_falsify(_params(args), args.requirements, all_=args.all, budget=args.budget,
                       seed=0 if args.seed is None else args.seed,
                       out=args.out, plot=args.plot, scheduler=args.scheduler)


def cmd_sweep(args) -> int:
    from .outputs import check_distinct, check_output_path
    check_output_path(args.out, suffixes=(".npz", ".json"), what="--out")
    if args.plot is not None:
        check_output_path(args.plot, suffixes=(".png", ".svg"), what="--plot")
    check_distinct({"--out": args.out, "--plot": args.plot})
    params = _params(args)
    loop = _loop_name("sweep", params, args)
    stage(f"{loop} over {' x '.join(g.split('=', 1)[0] for g in args.grid)}")
    return run_sweep(params, loop, args.grid, args.out, args.plot)


def run_sweep(params, loop: str, grid_specs: list[str], out: str, plot: str | None) -> int:
    """``windrower-verify sweep LOOP --grid K=LO:HI:N [--grid ...] --out FILE [--plot FIG]``.

    Parameters
    ----------
    params : Params
        The configuration.
    loop : str
        The catalogue loop (``windrower_verify.analysis.sweep.loop_names``).
    grid_specs : list of str
        ``KEY=LO:HI:N``, one or two.
    out : str
        The map, ``.npz`` or ``.json``.
    plot : str or None
        The figure, ``.svg`` or ``.png``.

    Returns
    -------
    int
        The exit code, 0.
    """
    import numpy as np

    from .analysis import sweep as S
    from .outputs import atomic_write_bytes
    S.check_loop(loop)
    if Path(out).suffix.lower() not in (".npz", ".json"):
        raise ConfigError(f"expected an output file ending in .npz or .json, found {out!r}", file="--out")
    if plot is not None and Path(plot).suffix.lower() not in (".svg", ".png"):
        raise ConfigError(f"expected a figure file ending in .svg or .png, found {plot!r}", file="--plot")
    grids = [S.parse_grid_spec(s) for s in grid_specs]
    result = S.sweep(params, loop, grids)
    atomic_write_bytes(out, S.encode_sweep(result, Path(out).suffix.lower().lstrip(".")))
    if plot is not None:
        from .figures.sweep import plot_sweep
        try:
            bounds = S.exact_bounds(params, result)
        except ImportError:
            bounds = None
        plot_sweep(result, plot, bounds)
    n_st = int(np.count_nonzero(result.stable))
    print(f"sweep {loop} over {' x '.join(result.names)}: {result.stable.size} points, "
          f"{n_st} stable; design {'stable' if result.shipped_stable else 'unstable'} "
          f"(spectral radius {result.shipped_radius:.4f}); wrote {out}" + (f" and {plot}" if plot else ""))
    return 0


def cmd_certify(args) -> int:
    import json
    from . import certcheck
    from .config.errors import read_input_text
    text = read_input_text(args.file, what="results", max_bytes=512 * 2 ** 20)
    try:
        doc = json.loads(text)
    except RecursionError:
        raise ConfigError("results file is nested too deeply", file=args.file) from None
    except ValueError as exc:
        raise ConfigError(f"results file is not JSON ({getattr(exc, 'msg', exc)})", file=args.file,
                          line=getattr(exc, "lineno", None)) from None
    verdicts = certcheck.check_document(doc)
    for v in verdicts:
        print(f"{'HOLDS' if v.ok else 'FAILS':6s} {v.check:40s} {v.kind:14s} {v.path}: {v.detail}")
    bad = [v for v in verdicts if not v.ok]
    if not verdicts:
        print(f"{args.file}: no certificates to check")
        return 1
    print(f"{len(verdicts) - len(bad)} of {len(verdicts)} certificates hold" +
          (f"; failing: {', '.join(v.check for v in bad)}" if bad else ""))
    return 1 if bad else 0


COMMANDS = {"certify": cmd_certify, "analyze": cmd_analyze, "claims": cmd_claims, "rlocus": cmd_rlocus, "simulate": cmd_simulate,
            "gate": cmd_gate, "report": cmd_report, "montecarlo": cmd_montecarlo,
            "sweep": cmd_sweep, "falsify": cmd_falsify, "sensitivity": cmd_sensitivity}

#: Commands that report their stages on stderr (the others are quick).
LONG_COMMANDS = ("analyze", "report", "gate", "sweep", "montecarlo", "falsify", "simulate", "sensitivity")


def _quiet_scipy_warning() -> None:
    """python-control's ss->tf of the filter loop leaves a ~1e-17 leading numerator
    coefficient; scipy's warning about it (``BadCoefficients``) says nothing actionable to a
    user.  Matched by its message, so that parsing and usage errors import no scipy."""
    import warnings
    warnings.filterwarnings("ignore", message="Badly conditioned filter coefficients")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    try:
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help, --version
            return int(exc.code or 0)
        _quiet_scipy_warning()
        from .outputs import exit_on_signals
        from . import progress
        quiet = bool(getattr(args, "quiet", False)) or args.command not in LONG_COMMANDS
        with exit_on_signals(), progress.session(args.command, quiet=quiet):
            return COMMANDS[args.command](args)
    except (ConfigError, UsageError) as exc:
        sys.stderr.write(f"error: {_one_line(str(exc))}\n")
        return 2
    except KeyboardInterrupt:  # a SIGINT before the handler was installed
        return _interrupted(argv, "SIGINT", 130)
    except SystemExit as exc:
        from .outputs import Interrupted
        if isinstance(exc, Interrupted):
            return _interrupted(argv, exc.name, int(exc.code))
        raise
    except BrokenPipeError:  # pragma: no cover
        return 0


def _interrupted(argv, name: str, code: int) -> int:
    """One line on stderr for a run ended by a signal (its outputs were left as they were)."""
    cmd = next((a for a in argv if a in COMMANDS), "")
    with contextlib.suppress(OSError, ValueError):
        sys.stderr.write(f"\nwindrower-verify{' ' + cmd if cmd else ''}: interrupted by {name}; "
                         f"outputs not yet written are left as they were (exit {code})\n")
        sys.stderr.flush()
    return code


#: Longest error line printed (a 200,000-character key is not echoed whole).
MAX_MESSAGE_CHARS = 600


def _one_line(text: str) -> str:
    text = " ".join(text.split("\n"))
    return text if len(text) <= MAX_MESSAGE_CHARS else text[:MAX_MESSAGE_CHARS - 3] + "..."


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
