"""The loop catalogue: the one list of the suite's linear loop models.

Every consumer -- the models, the exact intervals, the root loci, the sweeps, the
results document, the gate, the summaries, the report, the claims and the tests --
derives its loops from :data:`ENTRIES` (through :func:`entries`, :func:`get`,
:func:`active`).  Nothing else spells out which loops exist, which key is their gain,
which keys they depend on, which branch drives which valve region or which checks apply.

An entry is one model of one loop:

``model``
    ``"paper"``: the model the paper analyses (Figs. 5 and 10, Sec. 2.6);
    ``"hardware"``: the fuller model of what runs on the machine (the anti-aliasing filter
    on the measured current, both valve sides of the cylinder, the velocity plant with its
    exact, possibly fractional, transport delay);
    ``"reading"``: another reading of a printed statement (reported, never gated).
    The cylinder loop's paper model is also its hardware model on each valve side: the
    paper analyses region 1A and 1B separately (Sec. 2.5.1), and both are gated.

``gated``
    the gate checks the entry's stability, margins and (where ``specs`` names them) its
    performance specs.  Stability and margins are gated on every paper and hardware
    entry; the damping and settling specs read the entries of ``specs.model``.

``path``
    where the entry's loop object sits in the results document (a tuple of keys).

``uncertain``
    the plant parameters whose declared uncertainty the entry's robust interval covers:
    ``config key -> key of its relative uncertainty``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator, Mapping

from .config import Params

#: Regions of Fig. 7 in which each branch of Fig. 9 has a linear (region-1) loop:
#: branches 1 and 4 drive both sides (Eqs. 6, 8), branch 2 side A (Eq. 7), branch 3 side B.
BRANCH_REGIONS: Mapping[int, tuple[str, ...]] = {1: ("A", "B"), 2: ("A",), 3: ("B",), 4: ("A", "B")}

#: Branches whose settling time the paper specifies (the Eq. 5 design, Sec. 2.4);
#: branches 2 and 3 are deliberately overdamped near the setpoint and checked for damping only.
SETTLING_BRANCHES = (1, 4)

MODEL_KINDS = ("paper", "hardware", "reading")


#: The printed symbol of each loop gain, by its key's last part (the paper's names: Kpi of
#: Eq. 3, Kcp of Eq. 5, Kp of Eq. 14); any other key is printed by its last part.
GAIN_SYMBOLS = {"kpi": "Kpi", "kcp": "Kcp", "kp": "Kp"}


def gain_symbol(gain_key: str | None) -> str:
    """The printed symbol of a gain key (``"current.kpi"`` -> ``"Kpi"``; None -> ``"K"``)."""
    leaf = (gain_key or "K").rsplit(".", 1)[-1]
    return GAIN_SYMBOLS.get(leaf, leaf)


@dataclass(frozen=True)
class LoopEntry:
    """One linear loop model of the catalogue (see the module docstring)."""

    name: str                      # results / model name, e.g. "cylinder.branch1.A"
    family: str                    # "current" | "cylinder" | "velocity"
    check_id: str                  # gate check suffix, e.g. "cylinder.branch1.1A"
    label: str                     # short label for tables
    section: str                   # the paper's section
    figure: str | None             # the paper's figure, where it draws the loop
    model: str                     # "paper" | "hardware" | "reading"
    contents: str                  # what the model contains
    gain_key: str                  # config key of the scalar loop gain K
    dependent_keys: tuple[str, ...]  # every other config key the characteristic polynomial depends on
    path: tuple[str, ...]          # location in the results document
    gated: bool                    # stability and margins gated
    specs: tuple[str, ...] = ()    # performance specs that apply: "damping", "settling_time", "overshoot"
    branch: int | None = None
    side: str | None = None        # valve side "A" | "B" (region 1A / 1B)
    uncertain: tuple[tuple[str, str], ...] = ()  # (plant key, its relative-uncertainty key)
    variant: str | None = None     # key under its base loop's "variants", for non-base entries
    base: str | None = None        # the entry this one is a variant of
    overrides: Callable[[Params], Mapping[str, float]] | None = None  # parameters of a reading

    @property
    def region(self) -> str | None:
        return None if self.side is None else f"1{self.side}"

    @property
    def model_name(self) -> str:
        """The name the model builders know (a reading is its base model on other parameters)."""
        return self.base if self.overrides is not None else self.name

    @property
    def keys(self) -> tuple[str, ...]:
        """The gain key first, then the keys it depends on (the blame order)."""
        return (self.gain_key,) + self.dependent_keys

    def params_for(self, params: Params) -> Params:
        """The parameters this entry's model is built from (a reading overrides some)."""
        if self.overrides is None:
            return params
        return params.with_overrides(dict(self.overrides(params)))

    def applies(self, params: Params) -> bool:
        """Whether the entry exists for this configuration (a reading may coincide with the
        configured model, a whole-sample variant with the exact delay)."""
        if self.name == "cylinder.branch1.A.eq5_as_printed":
            return -abs(params.cylinder.branch1.zero) != params.cylinder.branch1.zero
        if self.name == "velocity.with_delay.samples":
            from .models.plants import delay_samples
            return bool(delay_samples(params.velocity.delay, params.velocity.sample_time)[1])
        return True

    # ---- models (python-control) and exact characteristic polynomials
    def loop_model(self, params: Params):
        """The python-control :class:`~windrower_verify.models.loops.LoopModel`."""
        from .models import loops
        p = self.params_for(params)
        if self.family == "current":
            return loops.current_loop(p, with_filter=self.name == "current.with_filter")
        if self.family == "cylinder":
            return loops.cylinder_loop(p, self.branch, self.side)
        delay = {"velocity": "none", "velocity.with_delay": "exact", "velocity.with_delay.samples": "samples"}
        return loops.velocity_loop(p, delay=delay[self.name])

    def find(self, doc: Mapping) -> Mapping | None:
        """The entry's loop object in a results document, or None."""
        node = doc
        for k in self.path:
            if not isinstance(node, Mapping) or k not in node:
                return None
            node = node[k]
        return node if isinstance(node, Mapping) else None


# --------------------------------------------------------------------------- the list

_CURRENT_KEYS = ("current.zero", "current.sample_time", "current.plant_gain", "current.solenoid_pole")
_CURRENT_UNC = (("current.plant_gain", "current.plant_gain_rel_uncertainty"),
                ("current.solenoid_pole", "current.solenoid_pole_rel_uncertainty"))
_VEL_KEYS = ("velocity.tau_i", "velocity.tau_d", "velocity.sample_time", "velocity.plant_gain",
             "velocity.time_constant")
_VEL_UNC = (("velocity.plant_gain", "velocity.plant_gain_rel_uncertainty"),
            ("velocity.time_constant", "velocity.time_constant_rel_uncertainty"))


def _cylinder_entries() -> list[LoopEntry]:
    out = []
    for b, sides in BRANCH_REGIONS.items():
        for s in sides:
            plant = "cylinder.plant.ka1" if s == "A" else "cylinder.plant.kb1"
            out.append(LoopEntry(
                name=f"cylinder.branch{b}.{s}", family="cylinder", check_id=f"cylinder.branch{b}.1{s}",
                label=f"cylinder br{b} 1{s}", section="Sec. 2.5.1", figure="Fig. 10", model="paper",
                contents=(f"Ccp(z) of branch {b} (Eq. 4) on ZOH(K{s}1/s) at the cylinder rate: valve side {s} "
                          f"(region 1{s}, Eq. 9); the paper's model and the hardware's linear mode on that side"),
                gain_key=f"cylinder.branch{b}.kcp",
                dependent_keys=(f"cylinder.branch{b}.zero", f"cylinder.branch{b}.pole", "cylinder.sample_time", plant),
                path=("loops", "cylinder", "branches", str(b), "regions", f"1{s}"), gated=True,
                specs=("damping", "settling_time") if b in SETTLING_BRANCHES else ("damping",),
                branch=b, side=s, uncertain=((plant, "cylinder.plant.ka1_rel_uncertainty"),)))
    return out


def _printed_eq5_zero(params: Params) -> Mapping[str, float]:
    return {"cylinder.branch1.zero": -abs(params.cylinder.branch1.zero)}


ENTRIES: tuple[LoopEntry, ...] = (
    LoopEntry(
        name="current", family="current", check_id="current", label="current", section="Sec. 2.3",
        figure="Fig. 5", model="paper",
        contents="Ci(z) (Eq. 3) on ZOH(Gs) at 100 Hz (Eq. 1): the anti-aliasing filter left out, as in Fig. 5",
        gain_key="current.kpi", dependent_keys=_CURRENT_KEYS, path=("loops", "current"), gated=True,
        specs=("damping", "settling_time"), uncertain=_CURRENT_UNC),
    LoopEntry(
        name="current.with_filter", family="current", check_id="current.with_filter",
        label="current (+ filter Gf)", section="Sec. 2.3", figure=None, model="hardware",
        contents=("Ci(z) on ZOH(Gs Gf): the anti-aliasing filter (Eq. 2) kept on the measured current, "
                  "as the hardware has it"),
        gain_key="current.kpi", dependent_keys=_CURRENT_KEYS + ("current.filter_num", "current.filter_den"),
        path=("loops", "current", "variants", "with_filter"), gated=True, specs=("damping", "settling_time"),
        uncertain=_CURRENT_UNC, variant="with_filter", base="current"),
    *_cylinder_entries(),
    LoopEntry(
        name="cylinder.branch1.A.eq5_as_printed", family="cylinder", check_id="cylinder.branch1.1A.eq5_as_printed",
        label="cylinder br1 1A (Eq. 5 sign as printed)", section="Sec. 2.4", figure="Fig. 10", model="reading",
        contents="branch 1 in region 1A with Eq. 5's zero as printed, (z + 0.6): the zero at -0.6",
        gain_key="cylinder.branch1.kcp",
        dependent_keys=("cylinder.branch1.zero", "cylinder.branch1.pole", "cylinder.sample_time",
                        "cylinder.plant.ka1"),
        path=("loops", "cylinder", "branches", "1", "variants", "eq5_as_printed"), gated=False,
        branch=1, side="A", variant="eq5_as_printed", base="cylinder.branch1.A", overrides=_printed_eq5_zero),
    LoopEntry(
        name="velocity", family="velocity", check_id="velocity", label="velocity", section="Sec. 2.6",
        figure=None, model="paper",
        contents="Eq. 14 PID with tachometric derivative on ZOH(Gv) (Eq. 12) with the delay dropped",
        gain_key="velocity.kp", dependent_keys=_VEL_KEYS, path=("loops", "velocity"), gated=True,
        specs=("overshoot",), uncertain=_VEL_UNC),
    LoopEntry(
        name="velocity.with_delay", family="velocity", check_id="velocity.with_delay",
        label="velocity (+ delay)", section="Sec. 2.6", figure=None, model="hardware",
        contents="Eq. 14 on ZOH(Gv) with Gv's transport delay kept exactly (modified z-transform)",
        gain_key="velocity.kp", dependent_keys=_VEL_KEYS + ("velocity.delay",),
        path=("loops", "velocity", "with_delay"), gated=True, specs=("overshoot",),
        # the time constant's uncertainty is proved on the paper's model (no delay) only: the
        # branch and bound over (tau, delay) is not yet within the suite's budget
        uncertain=(("velocity.plant_gain", "velocity.plant_gain_rel_uncertainty"),
                   ("velocity.delay", "velocity.delay_rel_uncertainty"))),
    LoopEntry(
        name="velocity.with_delay.samples", family="velocity", check_id="velocity.with_delay.samples",
        label="velocity (+ delay, whole samples)", section="Sec. 2.6", figure=None, model="reading",
        contents="Eq. 14 on ZOH(Gv) with the delay rounded to whole samples",
        gain_key="velocity.kp", dependent_keys=_VEL_KEYS + ("velocity.delay",),
        path=("loops", "velocity", "with_delay", "variants", "whole_samples"), gated=False,
        variant="whole_samples", base="velocity.with_delay"),
)

_BY_NAME = {e.name: e for e in ENTRIES}
FAMILIES = ("current", "cylinder", "velocity")
NAMES = tuple(e.name for e in ENTRIES)


def entries(*, family: str | None = None, gated: bool | None = None, model: str | None = None) -> Iterator[LoopEntry]:
    """The catalogue's entries in report order, optionally filtered."""
    for e in ENTRIES:
        if family is not None and e.family != family:
            continue
        if gated is not None and e.gated != gated:
            continue
        if model is not None and e.model != model:
            continue
        yield e


def active(params: Params, **filters) -> list[LoopEntry]:
    """The entries that exist for this configuration (see :meth:`LoopEntry.applies`)."""
    return [e for e in entries(**filters) if e.applies(params)]


def get(name: str) -> LoopEntry:
    """The entry of a loop name; KeyError with the known names otherwise."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown loop {name!r}: expected one of {', '.join(NAMES)}") from None


def by_check_id(check_id: str) -> LoopEntry:
    for e in ENTRIES:
        if e.check_id == check_id:
            return e
    raise KeyError(check_id)


def branch_entries(branch: int) -> list[LoopEntry]:
    """The region-1 entries a branch drives (its base models, no readings)."""
    return [e for e in ENTRIES if e.family == "cylinder" and e.branch == branch and e.variant is None]


def cylinder_keys() -> tuple[str, ...]:
    """Every config key of the switched cylinder loop (blame candidates of its certificate)."""
    keys: list[str] = []
    for b in BRANCH_REGIONS:
        keys += [f"cylinder.branch{b}.kcp", f"cylinder.branch{b}.zero", f"cylinder.branch{b}.pole"]
    return tuple(keys) + ("cylinder.sample_time", "cylinder.plant.ka1", "cylinder.plant.kb1",
                          "cylinder.plant.area_ratio", "cylinder.plant.ka1_rel_uncertainty",
                          "cylinder.plant.ka3", "cylinder.plant.ka3_rel_uncertainty",
                          "cylinder.delta1", "cylinder.delta2", "cylinder.delta3")


def choose(loop: str, *, branch: int | None = None, region: str | None = None, variant: str = "paper") -> LoopEntry:
    """The entry a command line names: LOOP (a family or a full name), ``--branch``,
    ``--region`` and ``--variant``; ValueError naming the valid choices otherwise.
    Options that do not apply to the chosen loop are rejected."""
    if loop in _BY_NAME and loop not in FAMILIES:
        if branch is not None or region is not None or variant != "paper":
            raise ValueError(f"{loop!r} is a full loop name: --branch, --region and --variant do not apply")
        return _BY_NAME[loop]
    if loop not in FAMILIES:
        raise ValueError(f"unknown loop {loop!r}: expected one of {', '.join(FAMILIES)} or a full loop name "
                         f"({', '.join(NAMES)})")
    if loop != "cylinder" and (branch is not None or region is not None):
        raise ValueError(f"--branch and --region apply to the cylinder loop only, not to {loop!r}")
    fam = [e for e in ENTRIES if e.family == loop]
    if loop == "cylinder":
        b = 1 if branch is None else branch
        if b not in BRANCH_REGIONS:
            raise ValueError(f"--branch must be one of {', '.join(map(str, BRANCH_REGIONS))}, not {b}")
        sides = BRANCH_REGIONS[b]
        side = region or sides[0]
        if side not in sides:
            raise ValueError(f"branch {b} drives region(s) {', '.join('1' + s for s in sides)}, not 1{side}")
        base = _BY_NAME[f"cylinder.branch{b}.{side}"]
        if variant == "paper":
            return base
        for e in fam:
            if e.base == base.name and e.variant == variant:
                return e
        raise ValueError(f"branch {b} region 1{side} has no variant {variant!r}")
    names = {"paper": next(e for e in fam if e.base is None and e.model == "paper")}
    for e in fam:
        if e.variant is not None:
            names[e.variant] = e
        elif e.model == "hardware":
            names[e.name.split(".", 1)[1]] = e
    if variant not in names:
        raise ValueError(f"the {loop} loop has variants {', '.join(repr(v) for v in names)}, not {variant!r}")
    return names[variant]


def variants_of(family: str) -> tuple[str, ...]:
    """The ``--variant`` names a family accepts (for the command line's help)."""
    out = ["paper"]
    for e in ENTRIES:
        if e.family != family:
            continue
        if e.variant is not None and e.variant not in out:
            out.append(e.variant)
        elif e.variant is None and e.model == "hardware":
            out.append(e.name.split(".", 1)[1])
    return tuple(out)
