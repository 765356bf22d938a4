"""Switched-system Lyapunov analysis of the cylinder position loop (Sec. 2.4-2.5, Fig. 9).

The paper proves each branch stable by its root locus and concludes that the switched
controller is stable ("the other branches ... retain the same basic root locus profile.
Hence, the system is stable in regions 1A and 1B", Sec. 2.5.1).  Stability of every mode
does not imply stability under switching.  This module builds the modes, searches a
common quadratic Lyapunov function with cvxpy + Clarabel, and never trusts the solver:
every certificate is re-checked numerically and then proved in exact rational arithmetic
(:mod:`.certify`).

Realisation of the controller state (it matters when the compensator switches)
-------------------------------------------------------------------------------
The bank of lag compensators of Fig. 8 is taken to run *as a bank*: every compensator
is updated at every sample with the same error e = r - y, and the switch of Fig. 9
only selects whose output uc drives the deadzone inversion.  Each compensator's output
is then a function of the error history alone, whatever its internal realisation, so
switching keeps every state meaningful.  Written minimally, the bank keeps one filter
state per distinct compensator pole q::

    w_q[k+1] = q w_q[k] + e[k]                       (e = r - y = -ytilde)
    uc[k]    = Kcp_n ((pole_n - zero_n) w_{pole_n}[k] + e[k])   (branch n selected)

since Kcp (z - zero)/(z - pole) = Kcp (1 + (pole - zero)/(z - pole)).  The state is
x = (ytilde, w_q1, ..., w_qm), ytilde = y - r in mm, the poles q sorted ascending.  With
the shipped design (one pole for all four branches) x = (y - r, w).

Modes (every branch in every region it can drive, Fig. 7 / Fig. 9)
------------------------------------------------------------------
plant in a sample: ytilde[k+1] = ytilde[k] + T K uc[k]  (ZOH of dy/dt = K uc), so
A(K) = [[1 - T K Kcp, T K Kcp (pole - zero) ...], [-1, q, ...], ...], affine in K.

* region 1A / 1B  K = ka1 / kb1 at the vertices (1 -/+ ka1_rel_uncertainty).
* region 2A / 2B  blocked flow, K = 0 (Eq. 10): marginal, eigenvalue 1.
* region 3A / 3B  Eq. 11, dy/dt = KA3 y uc = (KA3 y) uc: the integrator with the
  state-dependent gain K = KA3 |y| in (0, KA3 (1 + ka3_rel_uncertainty) * stroke]; over a
  sample the exact map is ytilde[k+1] = ytilde[k] + T Kbar uc with Kbar between
  KA3 y[k] and KA3 y[k+1], so the vertices K = 0 and K = KA3_max * stroke cover it.
* branch 4's band |uc| < delta3 (zero current, both ports to tank, the spring centres
  the cylinder, r = 0): ytilde[k+1] = lam ytilde[k] with an unprinted spring-return rate,
  covered by the vertices lam = 0 and lam = 1 (every rate >= 0).

A Lyapunov inequality Ai' P Ai <= P is convex in Ai (Schur complement), so a P valid at
the vertices holds on the whole segment between them, also when the gain varies from
sample to sample.  The same segment [0, K_max] also holds every sector effect of the
inversion (flow ~ uc - delta2 beyond the deadband, saturation at uc_max): each is an
effective gain in [0, K].  The exact matrices are computed in rational arithmetic from
the configured decimals read exactly (0.8 -> 4/5, the exact intervals' reading); the solver
gets their nearest floats.

Allowed transitions (Fig. 9 read from Sec. 2.4): for a setpoint r > 0 branches 1 and 2
alternate (|e| vs delta1); r < 0: branches 1 and 3; r = 0: branch 4 only ("Branch 4 is
used when rcp = 0").  Within a branch the region follows uc and y, arbitrarily.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field
from fractions import Fraction
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..config import Params
from . import certify as ex
from .records import SectionRecord

SOLVER = "CLARABEL"
FALLBACK_SOLVER = "SCS"    # tried when SOLVER does not reach an accurate "optimal"
#: keyword options per solver (cvxpy names); SCS is run to tight tolerances
SOLVER_OPTIONS = MappingProxyType({"CLARABEL": MappingProxyType({}),
                                   "SCS": MappingProxyType({"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 20000})})
MARGIN_TOL = 1e-9          # solver margin t below this is not a certificate
BISECTION_STEPS = 12
DECAY_SLACK = 0.05         # certified rho^2 = rho*^2 + slack (1 - rho*^2)
SEARCH_LEN = 12            # longest power in destabilising-sequence search
DWELL_MAX = 400            # samples

REALISATION = (
    "Bank realisation: every lag compensator of Fig. 8 is updated at every sample with the "
    "same error e = r - y and the switch selects whose output drives the inversion; minimal "
    "form: one filter state per distinct pole q, w_q[k+1] = q w_q[k] + e[k], and branch n "
    "outputs uc = Kcp_n ((pole_n - zero_n) w_{pole_n} + e). State x = (y - r [mm], w_q ...), "
    "poles ascending. The mode matrices are exact rationals computed from the configured "
    "decimals read exactly (0.8 -> 4/5); the solver sees their nearest floats.")


@dataclass(frozen=True)
class Mode:
    """One linear mode x[k+1] = A x[k] of a switched system."""

    name: str
    A: tuple                      # exact: tuple of tuples of Fraction
    branch: int | None = None
    regions: tuple = ()
    group: tuple = ()             # Fig. 9 setpoint groups in which the mode can run
    gain: str = ""                # description of the plant gain at this vertex

    @property
    def n(self) -> int:
        return len(self.A)

    def exact(self) -> list:
        return [list(r) for r in self.A]

    def float(self) -> np.ndarray:
        return np.array([[float(v) for v in r] for r in self.A])


def modes_from_matrices(mats, names=None, groups=None) -> list:
    """Modes from float or rational matrices (each entry taken exactly)."""
    out = []
    for i, m in enumerate(mats):
        name = names[i] if names else f"A{i + 1}"
        out.append(Mode(name, tuple(tuple(ex.frac(v) for v in r) for r in m),
                        group=tuple(groups[i]) if groups else ("all",)))
    return out


# --------------------------------------------------------------------------- cylinder modes

def _f(x) -> Fraction:
    """The configured decimal, exactly (0.8 -> 4/5): the exact intervals' reading."""
    return Fraction(repr(float(x)))


REALISATIONS = {
    "bank": REALISATION,
    "observer": ("Single compensator state carried across switches, coefficients switched "
                 "(observer/transposed-direct form): s[k+1] = pole_n s[k] + Kcp_n (pole_n - zero_n) e[k], "
                 "uc = s + Kcp_n e; state (y - r, s), s in units of uc."),
    "direct": ("Shared difference-equation history, coefficients switched: uc[k] = pole_n uc[k-1] + "
               "Kcp_n (e[k] - zero_n e[k-1]); state (y - r, uc[k-1], e[k-1])."),
}


def cylinder_modes(params: Params, realisation: str = "bank") -> tuple[list, list]:
    """The cylinder loop's modes (see module docstring) and the state names.

    ``realisation``: "bank" (the analysis' reading), or the variants "observer" and
    "direct" (one compensator memory whose coefficients switch), see ``REALISATIONS``.
    """
    if realisation not in REALISATIONS:
        raise ValueError(f"realisation must be one of {sorted(REALISATIONS)}, not {realisation!r}")
    cyl = params.cylinder
    pl = cyl.plant
    T = _f(cyl.sample_time)
    d1 = _f(pl.ka1_rel_uncertainty)
    d3 = _f(pl.ka3_rel_uncertainty)
    ka1, kb1, ka3, stroke = _f(pl.ka1), _f(pl.kb1), _f(pl.ka3), _f(pl.stroke)
    br = {n: cyl[f"branch{n}"] for n in range(1, 5)}
    poles = sorted({_f(br[n].pole) for n in br})
    if realisation == "bank":
        n = 1 + len(poles)
        states = ["y - r (mm)"] + [f"w[pole={float(q)!r}] (mm*sample)" for q in poles]
    elif realisation == "observer":
        n, states = 2, ["y - r (mm)", "s (uc units)"]
    else:
        n, states = 3, ["y - r (mm)", "uc[k-1]", "e[k-1] (mm)"]

    def mat(branch: int, k: Fraction | None, lam: Fraction | None = None) -> tuple:
        b = br[branch]
        kcp, z0, p0 = _f(b.kcp), _f(b.zero), _f(b.pole)
        a = ex.zeros(n, n)
        if realisation == "bank":
            j = 1 + poles.index(p0)
            if lam is None:
                g = T * k * kcp
                a[0][0] = 1 - g
                a[0][j] = g * (p0 - z0)
            else:
                a[0][0] = lam
            for i, q in enumerate(poles):
                a[1 + i][0] = Fraction(-1)
                a[1 + i][1 + i] = q
        elif realisation == "observer":
            if lam is None:
                a[0][0], a[0][1] = 1 - T * k * kcp, T * k
            else:
                a[0][0] = lam
            a[1][0], a[1][1] = -kcp * (p0 - z0), p0
        else:
            # uc = p0 uc_prev - kcp ytilde - kcp z0 e_prev
            urow = [-kcp, p0, -kcp * z0]
            if lam is None:
                a[0] = [(1 if i == 0 else 0) + T * k * urow[i] for i in range(3)]
            else:
                a[0][0] = lam
            a[1] = list(urow)
            a[2][0] = Fraction(-1)
        return tuple(tuple(r) for r in a)

    lo1, hi1 = 1 - d1, 1 + d1
    k3max = ka3 * (1 + d3) * stroke
    rel1 = float(pl.ka1_rel_uncertainty)
    rel3 = float(pl.ka3_rel_uncertainty)
    specs = []  # (branch, regions, group, gain text, K or None, lam or None)
    grp = {1: ("r>0", "r<0"), 2: ("r>0",), 3: ("r<0",), 4: ("r=0",)}
    for b_ in (1, 2, 3, 4):
        sides = {1: "AB", 2: "A", 3: "B", 4: "AB"}[b_]
        for s in sides:
            k = ka1 if s == "A" else kb1
            kname = "ka1" if s == "A" else "kb1"
            specs.append((b_, (f"1{s}",), f"{kname}*(1-{rel1:g})", k * lo1, None))
            specs.append((b_, (f"1{s}",), f"{kname}*(1+{rel1:g})", k * hi1, None))
        if b_ in (2, 3):
            s = "A" if b_ == 2 else "B"
            specs.append((b_, (f"2{s}", f"3{s}"), "0 (blocked; Eq. 11 at y = 0)", Fraction(0), None))
            specs.append((b_, (f"3{s}",), f"ka3*(1+{rel3:g})*stroke", k3max, None))
        if b_ == 4:
            specs.append((b_, ("3A/3B zero current",), "spring return lam = 1", None, Fraction(1)))
            specs.append((b_, ("3A/3B zero current",), "spring return lam = 0", None, Fraction(0)))
    modes: list = []
    for b_, regs, gtext, k, lam in specs:
        a = mat(b_, k, lam)
        name = f"branch{b_}.{'/'.join(regs)}.K={gtext}" if lam is None else f"branch{b_}.{regs[0]}.{gtext}"
        modes.append(Mode(name, a, b_, regs, grp[b_], gtext))
    return modes, states


def merge_identical(modes: list) -> list:
    """Modes with exactly equal matrices merged (names joined in order)."""
    out: list = []
    for m in modes:
        for i, o in enumerate(out):
            if o.A == m.A:
                out[i] = Mode(o.name + " | " + m.name, o.A, o.branch if o.branch == m.branch else None,
                              tuple(dict.fromkeys(o.regions + m.regions)),
                              tuple(dict.fromkeys(o.group + m.group)), o.gain + " | " + m.gain)
                break
        else:
            out.append(m)
    return out


# --------------------------------------------------------------------------- classification

def classify(mode: Mode) -> dict:
    """'stable' (Schur), 'marginal' (simple eigenvalue exactly 1, the rest inside) or
    'unstable', decided exactly on the rational matrix."""
    a = mode.exact()
    c = ex.charpoly(a)
    rho = float(max(abs(np.linalg.eigvals(mode.float()))))
    if ex.schur_stable_poly(c):
        kind = "stable"
    elif sum(c) == 0:  # p(1) == 0: divide by (z - 1)
        q = [c[0]]
        for ck in c[1:-1]:
            q.append(ck + q[-1])
        kind = "marginal" if (sum(q) != 0 and ex.schur_stable_poly(q)) else "unstable"
    else:
        kind = "unstable"
    return {"kind": kind, "spectral_radius": rho}


# --------------------------------------------------------------------------- the LMI

@dataclass(frozen=True)
class SolverChoice:
    """The conic solvers an LMI analysis tries, in order, and their options.

    Parameters
    ----------
    primary : str
        cvxpy name of the solver tried first (default ``SOLVER``, Clarabel).
    fallback : str
        cvxpy name of the solver tried when ``primary`` gives no accurate "optimal"
        (default ``FALLBACK_SOLVER``, SCS); equal to ``primary`` means one solver only.
    options : Mapping
        Keyword options per solver name, passed to ``cvxpy.Problem.solve`` (default
        ``SOLVER_OPTIONS``); a solver without an entry is run with its defaults.

    Notes
    -----
    Every public function of this module that solves an LMI takes ``solvers=`` (default
    ``DEFAULT_SOLVERS``): the choice is an argument, not a module global to patch.
    """

    primary: str = SOLVER
    fallback: str = FALLBACK_SOLVER
    options: Mapping = field(default_factory=lambda: SOLVER_OPTIONS)

    @property
    def order(self) -> tuple:
        """The distinct solver names in the order they are tried."""
        return tuple(dict.fromkeys([self.primary, self.fallback]))

    def options_for(self, name: str) -> dict:
        """The keyword options for solver ``name`` (empty when none are given)."""
        return dict(self.options.get(name, {}))


#: the shipped choice: Clarabel, then SCS at tight tolerances
DEFAULT_SOLVERS = SolverChoice()


class _CommonLyapunov:
    """max t  s.t.  P >= t I, trace P = tr, rho2 P - A'PA >= t I (stable),
    Q'PV = 0 and W'(P - A'PA)W >= t I (marginal).  rho2 is a cvxpy Parameter (DPP).

    ``tr`` (default 1) is the trace normalisation; a rescaled problem uses the
    similarity-balanced matrices D^-1 A D (D diagonal, powers of two) and tr = n, whose
    certificate maps back as P = D^-1 P' D^-1 (see ``scale``)."""

    def __init__(self, stable: list, marginal: list, n: int, parametric: bool = True,
                 trace: float = 1.0, scale: np.ndarray | None = None, solvers: SolverChoice | None = None):
        import cvxpy as cp
        self.cp = cp
        self.P = cp.Variable((n, n), symmetric=True)
        self.t = cp.Variable()
        self.parametric = parametric
        self.scale = scale
        self.rho2 = cp.Parameter(nonneg=True, value=1.0) if parametric else 1.0
        I = np.eye(n)
        P, t = self.P, self.t
        cons = [P >> t * I, cp.trace(P) == trace]  # trace normalisation: t < 0 means no P
        for a in stable:
            m = self.rho2 * P - a.T @ P @ a
            cons.append(0.5 * (m + m.T) >> t * I)
        for a, v, q, w in marginal:
            if q.size and v.size:
                cons.append(q.T @ P @ v == 0)
            m = P - a.T @ P @ a
            k = w.shape[1]
            if k:
                mw = w.T @ m @ w
                cons.append(0.5 * (mw + mw.T) >> t * np.eye(k))
        self.prob = cp.Problem(cp.Maximize(t), cons)
        self.solves = 0
        self.solvers = solvers or DEFAULT_SOLVERS
        self.solver = self.solvers.primary

    def solve(self, rho2: float, solver: str | None = None) -> tuple[str, float | None, np.ndarray | None]:
        if self.parametric:
            self.rho2.value = rho2
        elif rho2 != 1.0:
            raise ValueError("a non-parametric problem is solved at rho^2 = 1 only")
        name = solver or self.solver
        try:
            with warnings.catch_warnings():  # an inaccurate status is handled (retried), not warned about
                warnings.simplefilter("ignore", UserWarning)
                self.prob.solve(solver=name, **self.solvers.options_for(name))
        except Exception as err:  # solver failure is inconclusive, never a pass
            self.solves += 1
            return f"error: {type(err).__name__}", None, None
        self.solves += 1
        st = self.prob.status
        if st != "optimal" or self.t.value is None or self.P.value is None:
            return st, None, None
        p = np.array(self.P.value)
        if self.scale is not None:
            p = p / np.outer(self.scale, self.scale)
            p = p / np.trace(p)
        return st, float(self.t.value), p


def _balance(mats: list) -> np.ndarray:
    """Diagonal similarity (powers of two) balancing the sum of |A_i| (scipy)."""
    from scipy.linalg import matrix_balance
    m = sum(np.abs(a) for a in mats)
    _, (d, _perm) = matrix_balance(m + np.eye(m.shape[0]), permute=False, separate=True)
    return np.asarray(d, dtype=float)


def _scaled_mode(m: Mode, d: np.ndarray) -> Mode:
    """The mode under x = D x': A' = D^-1 A D (exact: D holds powers of two)."""
    dd = [ex.frac(float(v)) for v in d]
    a = [[m.A[i][j] * dd[j] / dd[i] for j in range(m.n)] for i in range(m.n)]
    return Mode(m.name, tuple(tuple(r) for r in a), m.branch, m.regions, m.group, m.gain)


def solve_attempts(stable: list, marginal: list, mdata: list, n: int, parametric: bool, *,
                   solvers: SolverChoice | None = None):
    """The problems tried in order until one is solved accurately: the primary solver of
    ``solvers`` (default ``DEFAULT_SOLVERS``), it on the rescaled problem, the fallback
    solver, the fallback on the rescaled problem."""
    solvers = solvers or DEFAULT_SOLVERS
    def build(scale):
        if scale is None:
            st, mg = stable, list(zip(marginal, mdata))
            trace = 1.0
        else:
            st = [_scaled_mode(m, scale) for m in stable]
            sm = [_scaled_mode(m, scale) for m in marginal]
            mg = list(zip(sm, [marginal_data(m) for m in sm]))
            trace = float(n)
        return _CommonLyapunov([m.float() for m in st], [(m.float(), d[3], d[4], d[5]) for m, d in mg], n,
                               parametric=parametric, trace=trace, scale=scale, solvers=solvers)
    mats = [m.float() for m in stable + marginal]
    scale = _balance(mats) if mats else np.ones(n)
    plain, scaled = build(None), build(scale)
    out = []
    for solver in solvers.order:
        for prob, label in ((plain, "as built"), (scaled, "rescaled")):
            out.append((solver, label, prob))
    return out


def marginal_data(mode: Mode):
    v, q, w = ex.marginal_constraints(mode.exact())
    f = lambda m, n: np.array(ex.to_float(m)) if m else np.zeros((n, 0))
    return v, q, w, f(v, mode.n), f(q, mode.n), f(w, mode.n)


def common_lyapunov(modes: list, *, dt: float | None = None, decay: bool = True,
                    negative_control: bool = True, solvers: SolverChoice | None = None) -> dict:
    """Common quadratic Lyapunov function for ``modes`` with exact verification.

    Returns status ("feasible" | "infeasible" | "inconclusive"), certificate_verified,
    certificate, margin, contraction (certified rho), decay_rate (-ln rho / dt), solver
    (with ``attempts``: every solver/problem tried and its status), exact check items,
    and ``decided_by`` for an infeasible result.

    Solving: SOLVER on the problem as built; when its status is not an accurate
    "optimal" (optimal_inaccurate, user_limit, an error, ...), SOLVER on the rescaled
    problem (similarity-balanced modes, trace normalisation n), then FALLBACK_SOLVER on
    both.  "infeasible": a mode is not Schur stable, or the accurate solver's best margin
    t is < -MARGIN_TOL ("solver margin"), or (with ``negative_control``, when the result
    would otherwise be inconclusive) a periodic switching product is proved exactly to
    have spectral radius > 1 ("exact negative control"), which rules out every common
    quadratic Lyapunov function.  Otherwise no accurate answer is "inconclusive".
    ``solvers`` (default ``DEFAULT_SOLVERS``: SOLVER, then FALLBACK_SOLVER) names the two
    solvers and their options.
    """
    solvers = solvers or DEFAULT_SOLVERS
    info = [classify(m) for m in modes]
    stable = [m for m, c in zip(modes, info) if c["kind"] == "stable"]
    marginal = [m for m, c in zip(modes, info) if c["kind"] == "marginal"]
    unstable = [m.name for m, c in zip(modes, info) if c["kind"] == "unstable"]
    out = {"status": "inconclusive", "certificate_verified": False, "certificate": None,
           "margin": None, "contraction": None, "contraction_solver": None, "decay_rate": None,
           "solver": {"name": solvers.primary, "status": None, "solves": 0, "t_opt": None},
           "exact_check": None, "numeric_check": None, "unstable_modes": unstable,
           "mode_kinds": [c["kind"] for c in info]}
    if unstable:
        out["status"] = "infeasible"
        out["reason"] = "a mode is not Schur stable by itself"
        return out
    res = _common_lyapunov_solved(modes, stable, marginal, out, dt=dt, decay=decay, solvers=solvers)
    if res["status"] == "inconclusive" and negative_control:
        seq = destabilising_sequence(modes)
        if seq and seq["proved_exact"]:
            res["status"] = "infeasible"
            res["decided_by"] = "exact negative control"
            res["reason"] = ((res.get("reason") + "; ") if res.get("reason") else "") + (
                f"decided by the exact negative control: the switching product {seq['sequence']} has spectral "
                f"radius {seq['spectral_radius_product']:.6g} > 1 (proved >= {seq['proved_bound']} exactly), so "
                "no common quadratic Lyapunov function exists")
            res["negative_control"] = seq
    return res


def _common_lyapunov_solved(modes: list, stable: list, marginal: list, out: dict, *, dt, decay,
                            solvers: SolverChoice) -> dict:
    n = modes[0].n
    mdata = [marginal_data(m) for m in marginal]
    attempts = solve_attempts(stable, marginal, mdata, n, parametric=bool(decay and stable), solvers=solvers)
    tried = []
    prob = None
    st, t1, p1 = "not solved", None, None
    for solver, label, cand in attempts:
        st, t1, p1 = cand.solve(1.0, solver)
        tried.append({"solver": solver, "problem": label, "status": st})
        if st == "optimal":
            prob = cand
            prob.solver = solver
            break
    solves = sum(c.solves for c in {id(c): c for _s, _l, c in attempts}.values())
    out["solver"].update(status=st, t_opt=t1, attempts=tried,
                         name=prob.solver if prob is not None else solvers.primary)
    try:
        import clarabel
        import cvxpy
        import scs
        out["solver"].update(cvxpy=cvxpy.__version__, clarabel=clarabel.__version__, scs=scs.__version__)
    except Exception:  # pragma: no cover
        pass
    if prob is None:
        out["solver"]["solves"] = solves
        out["reason"] = ("no accurate solver answer at rho = 1 ("
                         + ", ".join(f"{a['solver']} {a['problem']}: {a['status']}" for a in tried) + ")")
        return out
    if t1 < -MARGIN_TOL:
        out["status"] = "infeasible"
        out["decided_by"] = "solver margin"
        out["solver"]["solves"] = solves
        out["reason"] = f"best common-P margin t = {t1:.3e} < 0"
        return out
    if t1 <= MARGIN_TOL:
        out["solver"]["solves"] = solves
        out["reason"] = f"common-P margin t = {t1:.3e} within the solver tolerance"
        return out
    # ---- decay rate: bisection on rho for the asymptotically stable modes
    rho_lo = max((classify(m)["spectral_radius"] for m in stable), default=0.0)
    lo, hi = rho_lo, 1.0
    if decay and stable:
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            s, t, _p = prob.solve(mid * mid)
            if s == "optimal" and t is not None and t > MARGIN_TOL:
                hi = mid
            else:
                lo = mid
        rho_star = hi
        rho2c = rho_star ** 2 + DECAY_SLACK * (1 - rho_star ** 2)
    else:
        rho_star, rho2c = 1.0, 1.0
    s, tc, pc = prob.solve(rho2c) if rho2c != 1.0 else (st, t1, p1)
    if s != "optimal" or tc is None or tc <= MARGIN_TOL:  # fall back to the rho = 1 certificate
        rho2c, tc, pc = 1.0, t1, p1
    out["solver"].update(solves=sum(c.solves for c in {id(c): c for _s, _l, c in attempts}.values()), t_certificate=tc)
    # ---- numeric re-check of the float certificate
    num = {"P_min_eig": float(np.linalg.eigvalsh(0.5 * (pc + pc.T)).min())}
    num["stable_min_eig"] = min((float(np.linalg.eigvalsh(pc - m.float().T @ pc @ m.float()).min())
                                 for m in stable), default=None)
    num["ok"] = num["P_min_eig"] > 0 and (num["stable_min_eig"] is None or num["stable_min_eig"] > 0)
    out["numeric_check"] = num
    # ---- exact certificate: rational P, exact equalities for the marginal modes
    pr = ex.rationalize(pc.tolist())
    rows = []
    for (v, q, _w, *_f) in mdata:
        rows += ex.constraint_rows(n, v, q)
    pr = ex.project_onto_constraints(pr, rows)
    rho2_exact = Fraction(rho2c).limit_denominator(10 ** 12) if rho2c != 1.0 else None
    chk = ex.check_lyapunov(pr, [(m.name, m.exact()) for m in stable],
                            [(m.name, m.exact()) for m in marginal], rho2_exact)
    out["exact_check"] = chk
    pivs = [it["min_pivot"] for it in chk["items"] if it["min_pivot"] is not None]
    out["margin_min_pivot"] = min(pivs) if pivs else None
    out["certificate_verified"] = bool(chk["verified"] and num["ok"])
    pf = np.array(ex.to_float(pr))
    out["certificate"] = {"P": pf.tolist(), "P_exact": ex.to_str(pr),
                          "rho2_exact": None if rho2_exact is None else str(rho2_exact)}
    if chk["verified"]:
        # the checker's form (windrower_verify.certcheck): re-verified from the document alone
        out["certificate"].update({
            "kind": "lyapunov", "check": "switched.certificate",
            "modes": {m.name: ex.to_str(m.exact()) for m in list(stable) + list(marginal)},
            "stable": [m.name for m in stable], "marginal": [m.name for m in marginal]})
    lam_max = float(np.linalg.eigvalsh(pf).max())
    margins = [float(np.linalg.eigvalsh(pf - m.float().T @ pf @ m.float()).min()) / lam_max for m in stable]
    for m, (v, q, w, *_r) in zip(marginal, mdata):
        if w:
            wf = np.array(ex.to_float(w))
            mm = wf.T @ (pf - m.float().T @ pf @ m.float()) @ wf
            margins.append(float(np.linalg.eigvalsh(0.5 * (mm + mm.T)).min()) / lam_max)
    out["margin"] = min(margins) if margins else None
    out["margin_definition"] = ("min over strict inequalities of lambda_min(P - A'PA)/lambda_max(P) "
                                "(marginal modes: on the complement of the eigenvalue-1 eigenvectors), "
                                "evaluated in float on the exact rational matrices; the proof is the "
                                "exact pivots in exact_check")
    if out["certificate_verified"]:
        out["status"] = "feasible"
        if rho2_exact is not None:
            rho_c = math.sqrt(float(rho2_exact))
            out["contraction"] = rho_c
            out["contraction_solver"] = rho_star
            if dt:
                out["decay_rate"] = -math.log(rho_c) / dt
    else:
        out["reason"] = "the rounded certificate failed the exact check"
    return out


# --------------------------------------------------------------------------- instability

def _transition_pairs(modes: list) -> list:
    """(i, j), i != j, for modes sharing a Fig. 9 group (switching allowed between them)."""
    pairs = []
    for i, a in enumerate(modes):
        for j, b in enumerate(modes):
            if i != j and set(a.group) & set(b.group):
                pairs.append((i, j))
    return pairs


def destabilising_sequence(modes: list, max_len: int = SEARCH_LEN) -> dict | None:
    """Search periodic switching sequences A_j^b A_i^a (a, b <= max_len, i -> j allowed)
    for a product with spectral radius > 1; the best one is proved exactly (the rational
    product has an eigenvalue of modulus >= r > 1).  Returns None if none is found."""
    if not modes:
        return None
    mats = [m.float() for m in modes]
    n = mats[0].shape[0]
    powers = [[np.eye(n)] for _ in mats]
    for i, a in enumerate(mats):
        for _ in range(max_len):
            powers[i].append(a @ powers[i][-1])
    best = (1.0, None)
    for i, a in enumerate(mats):  # single unstable modes
        r = float(max(abs(np.linalg.eigvals(a))))
        if r > best[0] + 1e-12:
            best = (r, [i])
    cand, seqs = [], []
    for i, j in _transition_pairs(modes):
        for a_ in range(1, max_len + 1):
            for b_ in range(1, max_len + 1):
                cand.append(powers[j][b_] @ powers[i][a_])
                seqs.append((i, a_, j, b_))
    if cand:
        ev = np.abs(np.linalg.eigvals(np.array(cand))).max(axis=1)
        lens = np.array([s[1] + s[3] for s in seqs], dtype=float)
        growth = ev ** (1.0 / lens)
        k = int(np.argmax(growth))
        if growth[k] > best[0] + 1e-12:
            i, a_, j, b_ = seqs[k]
            best = (float(growth[k]), [i] * a_ + [j] * b_)
    if best[1] is None:
        return None
    seq = best[1]
    prod = ex.product_growth([m.exact() for m in modes], seq)
    rho_prod = float(max(abs(np.linalg.eigvals(np.array(ex.to_float(prod))))))
    r = Fraction(1 + (rho_prod - 1) / 2).limit_denominator(10 ** 6)
    proved = r > 1 and ex.spectral_radius_at_least(prod, r)
    return {"sequence": [modes[i].name for i in seq], "sequence_index": seq, "length": len(seq),
            "spectral_radius_product": rho_prod, "growth_per_sample": best[0],
            "proved_exact": bool(proved), "proved_bound": str(r),
            "note": ("the periodic switching sequence (product applied first to last) has "
                     f"spectral radius {rho_prod:.6g} > 1: proved exactly via the Schur-Cohn "
                     f"test on the rational product's characteristic polynomial scaled by {r}")}


def simulate_switching(modes: list, *, P=None, sequence=None, steps: int = 400, runs: int = 32,
                       seed: int = 0) -> dict:
    """Cross-check by running the linear modes.

    random: ``runs`` random initial states, the mode drawn uniformly among the modes of
    one Fig. 9 group at every sample; worst-case: at every sample the allowed mode that
    maximises the next V = x'Px (or ||x|| without P).  Reports the largest ||x_k||/||x_0||
    and, with a certificate P, whether V ever increased (beyond 1e-9 relative) and the
    bound sqrt(cond P) a certified design cannot exceed.  With ``sequence`` (mode indices),
    also runs it periodically and reports the growth.
    """
    rng = np.random.default_rng(seed)
    mats = [m.float() for m in modes]
    n = mats[0].shape[0]
    groups = sorted({g for m in modes for g in m.group})
    members = {g: [i for i, m in enumerate(modes) if g in m.group] for g in groups}
    Pm = None if P is None else np.array(P, dtype=float)
    V = (lambda x: float(x @ Pm @ x)) if Pm is not None else (lambda x: float(x @ x))
    worst_ratio, v_increase = 0.0, 0.0
    for r_ in range(runs):
        g = groups[r_ % len(groups)]
        x0 = rng.standard_normal(n)
        x = x0.copy()
        idx = rng.choice(members[g], size=steps)
        for i in idx:
            xn = mats[i] @ x
            if Pm is not None:
                v_increase = max(v_increase, (V(xn) - V(x)) / max(V(x), 1e-300))
            x = xn
            worst_ratio = max(worst_ratio, float(np.linalg.norm(x) / np.linalg.norm(x0)))
    greedy_ratio = 0.0
    for g in groups:
        for r_ in range(4):
            x0 = rng.standard_normal(n)
            x = x0.copy()
            for _ in range(steps):
                nxt = [mats[i] @ x for i in members[g]]
                x = max(nxt, key=V)
                greedy_ratio = max(greedy_ratio, float(np.linalg.norm(x) / np.linalg.norm(x0)))
                if not np.isfinite(x).all() or np.linalg.norm(x) > 1e150:
                    break
    out = {"random_runs": runs, "steps": steps, "seed": seed,
           "random_max_norm_ratio": worst_ratio, "worst_case_max_norm_ratio": greedy_ratio}
    if Pm is not None:
        w = np.linalg.eigvalsh(Pm)
        bound = float(math.sqrt(w.max() / w.min()))
        out["lyapunov_bound"] = bound
        out["max_relative_V_increase"] = v_increase
        out["never_diverges"] = bool(max(worst_ratio, greedy_ratio) <= bound * (1 + 1e-9) and v_increase <= 1e-9)
    if sequence:
        x0 = np.ones(n) / math.sqrt(n)
        x = x0.copy()
        periods = max(1, steps // len(sequence))
        for _ in range(periods):
            for i in sequence:
                x = mats[i] @ x
        out["sequence_periods"] = periods
        out["sequence_norm_ratio"] = float(np.linalg.norm(x) / np.linalg.norm(x0))
        out["sequence_diverges"] = bool(out["sequence_norm_ratio"] > 1e3)
    return out


# --------------------------------------------------------------------------- dwell time

def _dwell_feasible(stable: list, pairs: list, N: int, solvers: SolverChoice):
    import cvxpy as cp
    n = stable[0].n
    I = np.eye(n)
    Ps = [cp.Variable((n, n), symmetric=True) for _ in stable]
    t = cp.Variable()
    cons = []
    for P, m in zip(Ps, stable):
        a = m.float()
        cons += [P >> t * I, P << I]
        e = P - a.T @ P @ a
        cons.append(0.5 * (e + e.T) >> t * I)
    for i, j in pairs:
        aN = np.linalg.matrix_power(stable[i].float(), N)
        e = Ps[i] - aN.T @ Ps[j] @ aN
        cons.append(0.5 * (e + e.T) >> t * I)
    prob = cp.Problem(cp.Maximize(t), cons)
    status = "error"
    for name in solvers.order:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                prob.solve(solver=name, **solvers.options_for(name))
        except Exception:
            status = "error"
            continue
        status = prob.status
        if status == "optimal" and t.value is not None:
            return "optimal", float(t.value), [np.array(P.value) for P in Ps]
    return status, None, None


def dwell_time(modes: list, dt: float | None = None, n_max: int = DWELL_MAX, *,
               solvers: SolverChoice | None = None) -> dict:
    """Minimum dwell time (Geromel & Colaneri, 2006, discrete time) for the asymptotically
    stable modes along the allowed transitions: P_i > 0, A_i'P_iA_i < P_i and
    (A_i^N)' P_j A_i^N < P_i for every allowed i -> j; then every switching signal that
    stays >= N samples in each mode is stable.  Feasibility is monotone in N (if N works,
    N + 1 does), so N is found by doubling and bisection; the certificate at N is proved
    exactly.  Marginal modes (eigenvalue 1) cannot be part of a dwell-time argument and
    are left out (listed).  ``solvers``: as in :func:`common_lyapunov`."""
    solvers = solvers or DEFAULT_SOLVERS
    kinds = [classify(m)["kind"] for m in modes]
    stable = [m for m, k in zip(modes, kinds) if k == "stable"]
    left_out = [m.name for m, k in zip(modes, kinds) if k != "stable"]
    out = {"method": "Geromel-Colaneri mode-dependent Lyapunov functions, exact re-check",
           "modes_left_out": left_out, "samples": None, "seconds": None, "verified": False}
    if not stable:
        out["reason"] = "no asymptotically stable mode"
        return out
    pairs = _transition_pairs(stable)
    if not pairs:
        out.update(samples=1, seconds=dt, verified=True, reason="no transitions between stable modes")
        return out
    ok = lambda N: (lambda r: r[0] == "optimal" and r[1] is not None and r[1] > MARGIN_TOL)(_dwell_feasible(stable, pairs, N, solvers))
    N, prev = 1, 0
    while N <= n_max and not ok(N):
        prev, N = N, N * 2
    if N > n_max:
        if not ok(n_max):
            out["reason"] = f"no certificate up to {n_max} samples"
            return out
        N = n_max
    lo, hi = prev, N  # ok(hi), not ok(lo) (lo = 0 means untested)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid
    st, t, Ps = _dwell_feasible(stable, pairs, hi, solvers)
    # exact check
    Pr = [ex.rationalize(P.tolist(), normalise=False) for P in Ps]
    items = []
    for i, (P, m) in enumerate(zip(Pr, stable)):
        a = m.exact()
        items.append(ex.is_pd(P)[0])
        items.append(ex.is_pd(ex.add(P, ex.congruence(a, P), Fraction(-1)))[0])
    for i, j in pairs:
        aN = ex.matpow(stable[i].exact(), hi)
        items.append(ex.is_pd(ex.add(Pr[i], ex.congruence(aN, Pr[j]), Fraction(-1)))[0])
    out.update(samples=hi, seconds=None if dt is None else hi * dt, verified=bool(all(items)),
               solver_margin=t, transitions=len(pairs),
               certificates_exact=[ex.to_str(P) for P in Pr])
    return out


# --------------------------------------------------------------------------- the analyses

def switched_stability(modes: list, *, dt: float | None = None, simulate: bool = True,
                       dwell: bool = True, solvers: SolverChoice | None = None) -> dict:
    """The whole switched-system analysis of a list of modes (JSON-ready); ``solvers``: as
    in :func:`common_lyapunov`."""
    res = common_lyapunov(modes, dt=dt, solvers=solvers)
    res["modes"] = [{"name": m.name, "kind": k, "branch": m.branch, "regions": list(m.regions),
                     "groups": list(m.group), "A": m.float().tolist(), "A_exact": ex.to_str(m.exact()),
                     "spectral_radius": classify(m)["spectral_radius"]}
                    for m, k in zip(modes, res.pop("mode_kinds"))]
    res["destabilising_sequence"] = None
    res["dwell_time"] = None
    if res["status"] != "feasible":
        res["destabilising_sequence"] = destabilising_sequence(modes)
        if dwell:
            res["dwell_time"] = dwell_time(modes, dt, solvers=solvers)
    else:
        res["dwell_time"] = {"needed": False, "reason": "a common quadratic Lyapunov function exists "
                             "(verified exactly): stability under arbitrary switching, no dwell time needed"}
    if simulate:
        seq = res["destabilising_sequence"]["sequence_index"] if res["destabilising_sequence"] else None
        P = res["certificate"]["P"] if res["certificate_verified"] else None
        res["simulation"] = simulate_switching(modes, P=P, sequence=seq)
    return res


GROUPS = ("r>0", "r<0", "r=0")


def per_group(modes: list, dt: float | None, *, solvers: SolverChoice | None = None) -> dict:
    """A common quadratic Lyapunov function for each Fig. 9 setpoint group (the modes
    that can follow one another without a setpoint change), each verified exactly;
    ``solvers``: as in :func:`common_lyapunov`."""
    out = {}
    for g in GROUPS:
        mg = [m for m in modes if g in m.group]
        if not mg:
            continue
        r = common_lyapunov(mg, dt=dt, decay=False, solvers=solvers)
        out[g] = {"modes": [m.name for m in mg], "status": r["status"],
                  "certificate_verified": r["certificate_verified"], "margin": r["margin"],
                  "t_opt": r["solver"]["t_opt"], "solver_status": r["solver"]["status"],
                  "P_exact": (r["certificate"] or {}).get("P_exact"), "reason": r.get("reason"),
                  "decided_by": r.get("decided_by")}
    return out


def realisation_variant(params: Params, realisation: str, *, solvers: SolverChoice | None = None) -> dict:
    """The same analysis under another controller-state realisation (no simulation,
    no dwell time): joint common P, per-group common P, destabilising-sequence search;
    ``solvers``: as in :func:`common_lyapunov`."""
    raw, states = cylinder_modes(params, realisation)
    modes = merge_identical(raw)
    dt = float(params.cylinder.sample_time)
    joint = common_lyapunov(modes, dt=dt, decay=False, solvers=solvers)
    groups = per_group(modes, dt, solvers=solvers)
    seq = destabilising_sequence(modes) if joint["status"] != "feasible" else None
    return {"realisation": REALISATIONS[realisation], "states": states, "modes": len(modes),
            "joint_status": joint["status"], "joint_certificate_verified": joint["certificate_verified"],
            "joint_t_opt": joint["solver"]["t_opt"], "joint_reason": joint.get("reason"),
            "joint_decided_by": joint.get("decided_by"),
            "per_group": {g: {k: v for k, v in r.items() if k != "P_exact"} for g, r in groups.items()},
            "all_groups_verified": bool(groups) and all(r["certificate_verified"] for r in groups.values()),
            "destabilising_sequence": seq}


@dataclass(frozen=True)
class SwitchedResult(SectionRecord):
    """The switched-system section as a frozen record: the fields every consumer reads are
    attributes; the whole section (``detail``, JSON-ready) is also readable as a mapping with
    the keys documented in :func:`analyze_lmi` (``result["status"]``, ``result.get(...)``)."""

    status: str                        # "feasible" | "infeasible" | "inconclusive"
    certificate_verified: bool
    margin: float | None
    decay_rate: float | None
    decided_by: str | None
    destabilising_sequence: Mapping | None
    all_groups_verified: bool
    detail: Mapping

    @classmethod
    def from_section(cls, d: Mapping) -> "SwitchedResult":
        return cls(str(d.get("status")), bool(d.get("certificate_verified")), d.get("margin"), d.get("decay_rate"),
                   d.get("decided_by"), d.get("destabilising_sequence"), bool(d.get("all_groups_verified")),
                   MappingProxyType(dict(d)))


def analyze_lmi(params: Params, *, simulate: bool = True, variants: bool = True,
                solvers: SolverChoice | None = None) -> SwitchedResult:
    """Switched-system Lyapunov analysis of the cylinder loop of ``params`` (JSON-ready).

    Keys: status, certificate_verified, certificate {P, P_exact, rho2_exact}, margin,
    margin_definition, contraction (certified rho: V(x+) <= rho^2 V(x) in every
    asymptotically stable mode), contraction_solver, decay_rate (-ln rho / T, 1/s),
    modes [...], realisation, states, solver {...}, exact_check, numeric_check,
    destabilising_sequence, dwell_time, simulation (if ``simulate``), per_group
    {"r>0" | "r<0" | "r=0": {...}}, all_groups_verified, variants {"observer", "direct"}
    (if ``variants``).  ``status`` is that of ONE common P for every mode (arbitrary
    switching among all of them); ``per_group`` is what Fig. 9 needs between setpoint changes.
    ``solvers`` (default ``DEFAULT_SOLVERS``) is the solver choice of every LMI solved.
    """
    raw, states = cylinder_modes(params)
    modes = merge_identical(raw)
    dt = float(params.cylinder.sample_time)
    res = switched_stability(modes, dt=dt, simulate=simulate, solvers=solvers)
    res["realisation"] = REALISATION
    res["states"] = states
    res["modes_before_merging"] = len(raw)
    res["transitions"] = ("Fig. 9 read from Sec. 2.4: r > 0: branches 1 <-> 2; r < 0: 1 <-> 3; "
                          "r = 0: branch 4 only; regions within a branch switch arbitrarily. The "
                          "common-P search (status) covers arbitrary switching among all modes; "
                          "per_group covers each setpoint group.")
    groups = per_group(modes, dt, solvers=solvers)
    res["per_group"] = groups
    res["all_groups_verified"] = bool(groups) and all(r["certificate_verified"] for r in groups.values())
    if variants:
        res["variants"] = {name: realisation_variant(params, name, solvers=solvers) for name in ("observer", "direct")}
    return SwitchedResult.from_section(res)


# --------------------------------------------------------------------------- negative controls

def classic_unstable_pairs() -> dict:
    """Textbook pairs of Schur-stable matrices that switching destabilises (exact rationals)."""
    a = Fraction(7, 10)
    h = Fraction(1, 2)
    return {
        "shear-pair": ([[a, a], [0, a]], [[a, 0], [a, a]]),      # product spectral radius 0.49*2.618 > 1
        "nilpotent-swap": ([[0, 2], [0, h]], [[h, 0], [2, 0]]),  # A1 A2 = [[4, 0], [1, 0]]
    }


def negative_control(mats, names=None, *, solvers: SolverChoice | None = None) -> dict:
    """Switched analysis of an arbitrary set of matrices (all may switch arbitrarily);
    ``solvers``: as in :func:`common_lyapunov`."""
    modes = modes_from_matrices(mats, names)
    return switched_stability(modes, dt=None, simulate=True, solvers=solvers)


#: Overrides of this very loop: branch 1 (and 4) with a gain that passes the root-locus
#: test in 1A and 1B (0 < Kcp < 2.25/(K T) for both sides, nominal plant), branches 2 and
#: 3 as shipped, no plant uncertainty.  Every mode is Schur stable; switching is not.
LOOP_NEGATIVE_OVERRIDES = {"cylinder.branch1.kcp": 600.0, "cylinder.branch4.kcp": 600.0,
                           "cylinder.plant.ka1_rel_uncertainty": 0.0}


def loop_negative_control(params: Params, overrides: dict | None = None, *,
                          solvers: SolverChoice | None = None) -> dict:
    """analyze_lmi on the shipped design with ``LOOP_NEGATIVE_OVERRIDES`` (or others)."""
    return analyze_lmi(params.with_overrides(overrides or LOOP_NEGATIVE_OVERRIDES), solvers=solvers)


# --------------------------------------------------------------------------- robustness

def max_certified_uncertainty(params: Params, key: str = "cylinder.plant.ka1_rel_uncertainty",
                              steps: int = 12, hi: float = 0.95, *, solvers: SolverChoice | None = None) -> dict:
    """Largest value of ``key`` (a relative uncertainty) for which ONE common P exists
    for every bank-realisation mode, by bisection on the solver's margin; the lower end
    found is then verified exactly (the upper end is a solver estimate, not a proof)."""
    def ok(val: float) -> bool:
        modes = merge_identical(cylinder_modes(params.with_overrides({key: val}))[0])
        r = common_lyapunov(modes, decay=False, negative_control=False, solvers=solvers)
        return r["status"] == "feasible"
    lo = 0.0
    if not ok(lo):
        return {"key": key, "certified_up_to": None, "reason": "not certified even without uncertainty"}
    if ok(hi):
        return {"key": key, "certified_up_to": hi, "upper_estimate": None, "steps": 0}
    up = hi
    for _ in range(steps):
        mid = 0.5 * (lo + up)
        if ok(mid):
            lo = mid
        else:
            up = mid
    return {"key": key, "certified_up_to": lo, "not_certified_at": up, "steps": steps,
            "note": "certified_up_to is verified exactly; not_certified_at is where the solver found no P"}
