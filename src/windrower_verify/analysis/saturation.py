"""The velocity loop with its actuator saturation and its transport delay (Sec. 2.6, Eq. 14).

Absolute stability (discrete circle criterion)
----------------------------------------------
With r = 0 the loop is u = -H(z) v, v = sat(u), where H = Kp (C + D) ZOH(Gv) is the open
loop broken at the plant input (``LoopModel.open_loop``).  For a memoryless nonlinearity
in the sector [eps, 1] (0 < eps < 1) the discrete circle criterion asks that the loop with
the linear gain eps be Schur stable and that

    Re[(1 + H(e^{jw})) / (1 + eps H(e^{jw}))] > 0   for all w in [0, pi/T],

i.e. a(w) + eps b(w) > 0 with a = 1 + Re H and b = Re H + |H|^2 (multiply by
|1 + eps H|^2).  The condition is linear in eps, so the smallest admissible eps is
max(0, max over {a <= 0} of -a/b), evaluated on a dense frequency grid (numerical, not
exact).  sat(u)/u >= eps holds for |u| <= u_max/eps, so the result is regional: the
loop is absolutely stable while the unsaturated PID output stays below u_max/eps.
When min Re(1 + H) > 0 the frequency condition holds for every eps < 4 min(1 + Re H)
(b >= -1/4 always), and Re(k H) > -1 for every k in (0, 1] so the Nyquist count, hence
stability, of the k-loop is the same for all of them as for the configured loop (k = 1):
then every sector [eps, 1], eps > 0, is certified.
The sector [0, 1] itself (eps = 0) can never be certified: H has the PID integrator's
pole at z = 1, so the loop with the gain 0 is not asymptotically stable.  That is the
integrator windup the paper's conditional integration prevents.

Delay margin
------------
The largest extra input delay the loop tolerates: at each gain crossover w_c of the
loop, phase margin / w_c (python-control ``stability_margins`` gives the crossover with
the smallest margin; all crossovers are also found on a grid).  Cross-check: the
eigenvalues of ``velocity_loop`` with ``velocity.delay`` overridden and kept exactly
(modified z-transform), the first delay at which a closed-loop pole leaves the unit disc.
"""

from __future__ import annotations

import math
from fractions import Fraction

import control as ct
import numpy as np
from scipy.optimize import brentq

from ..config import Params
from ..models import loops

GRID = 20000
EPS_SLACK = 1.05       # sector lower bound checked at 1.05 * eps_min
EPS_PROBE = 1e-3       # representative small eps at which the eps-loop is checked


def _freq_grid(T: float) -> np.ndarray:
    wn = math.pi / T
    return np.unique(np.concatenate([np.geomspace(1e-4, wn, GRID), np.linspace(wn / GRID, wn, GRID)]))


def _H(loop: loops.LoopModel):
    """The open loop as a transfer function (cheap to evaluate on a dense grid)."""
    return ct.tf(loop.open_loop(loop.gain))


def _resp(H, w: np.ndarray, T: float) -> np.ndarray:
    z = np.exp(1j * np.asarray(w, dtype=float) * T)
    return np.polyval(H.num[0][0], z) / np.polyval(H.den[0][0], z)


def _schur(loop: loops.LoopModel, k: float) -> tuple[bool, float]:
    rho = float(np.max(np.abs(loop.poles(k))))
    return rho < 1.0, rho


def certify_frequency_condition(params: Params, delay: str, eps: float | Fraction) -> dict:
    """The circle criterion's frequency condition, certified: with H = K N/D on the unit circle,
    Re[(1 + H) conj(1 + eps H)] |D|^2 = |D|^2 + K (1 + eps) Re(N conj D) + eps K^2 |N|^2 is a
    polynomial R(x) in x = cos(w T) (Chebyshev, exact_range's circle polynomials).  D has the
    PID integrator's exact root z = 1, so R(1) = 0 exactly and R = (1 - x) R1; the condition
    holds on (0, pi/T] iff R1 > 0 on [-1, 1] (the other roots of D are inside the disc), proved
    by isolating R1's real roots with python-flint (none in [-1, 1]) and its sign at x = 0.
    ``eps`` is read as its decimal; K is the configured gain's decimal."""
    import flint
    import sympy as sp
    from flint import arb, arb_poly, fmpq

    from . import exact_range as er
    name = "velocity" if delay == "none" else "velocity.with_delay"
    cp = er.char_for(params, name)
    e = Fraction(repr(float(eps))) if not isinstance(eps, Fraction) else eps
    kq = Fraction(repr(float(params.velocity.kp)))
    d_ex, n_ex = er._coeffs_asc(cp.den), er._coeffs_asc(cp.num)
    if sp.expand(sum(d_ex)) != 0:
        return {"certified": False, "method": "not certified: D(1) is not exactly 0 (no integrator)"}
    out = {"certified": False, "eps": str(e), "method": "not decided"}
    for prec in er.PRECISIONS:
        with flint.ctx.workprec(prec):
            try:
                d = [er._arb_of(c) for c in d_ex]
                n = [er._arb_of(c) for c in n_ex]
                add, mul, scal = (lambda a, b: a + b), (lambda a, b: a * b), (lambda c, a: c * a)
                _, P, _ = er._circle_polys(d, n, arb(0), add, mul, scal)
                _, _, DD = er._circle_polys(d, d, arb(0), add, mul, scal)
                _, _, NN = er._circle_polys(n, n, arb(0), add, mul, scal)
                K, E = arb(fmpq(kq.numerator, kq.denominator)), arb(fmpq(e.numerator, e.denominator))
                L = max(len(P), len(DD), len(NN))
                pad = lambda c: list(c) + [arb(0)] * (L - len(c))  # noqa: E731
                R = [a + K * (1 + E) * b + E * K * K * c for a, b, c in zip(pad(DD), pad(P), pad(NN))]
                if e == 0:
                    # R = (1 - x) R1: synthetic division by (x - 1); the remainder is R(1) = |D(1)|^2 +
                    # K Re(N(1) D(1)) = 0 exactly (D(1) = 0 exactly, checked above)
                    q, acc = [], arb(0)
                    for c in reversed(R):
                        acc = acc + c
                        q.append(acc)
                    rem = q.pop()
                    if not rem.contains(0):
                        return {"certified": False, "method": "not certified: R(1) != 0"}
                    R1 = [-c for c in reversed(q)]      # R / (1 - x)
                else:
                    R1 = R                              # R(1) = eps K^2 |N(1)|^2 > 0: no factor
                roots = er._real_roots(arb_poly(R1), prec == er.PRECISIONS[-1])
                at0 = arb_poly(R1)(arb(0))
                if roots:
                    out.update(certified=False, method=f"the frequency condition fails or is not decided: "
                               f"R1 has {len(roots)} real root(s) in [-1, 1]")
                    return out
                if not at0 > 0:
                    if at0 < 0:
                        out.update(method="the frequency condition fails (R1 < 0 on [-1, 1])")
                        return out
                    raise er._Undecided
                out["certificate"] = {"kind": "circle_positive", "check": f"circle_criterion.{name}",
                                      "den": [sp.sstr(c) for c in d_ex], "num": [sp.sstr(c) for c in n_ex],
                                      "gain": str(kq), "eps": str(e)}
                out.update(certified=True, degree=len(R1) - 1, precision_bits=prec,
                           method=f"certified: R1(x) (degree {len(R1) - 1}) has no real root in [-1, 1] (root "
                                  f"isolation in ball arithmetic, python-flint) and R1(0) > 0")
                return out
            except er._Undecided:
                continue
    return out


def circle_criterion(params: Params, delay: str = "none") -> dict:
    """Smallest sector [eps, 1] of the saturation for which the discrete circle criterion
    certifies the velocity loop (``delay`` as in ``models.loops.velocity_loop``)."""
    loop = loops.velocity_loop(params, delay=delay)
    v = params.velocity
    T = float(v.sample_time)
    H = _H(loop)
    w = _freq_grid(T)
    h = _resp(H, w, T)
    a = 1.0 + h.real
    b = h.real + np.abs(h) ** 2
    bad = a <= 0
    impossible = bool(np.any(bad & (b <= 0)))
    eps_min = 0.0 if not np.any(bad) else float(np.max(-a[bad] / b[bad]))
    out = {"loop": loop.name, "delay": delay, "sector": None, "eps_min": eps_min, "grid_points": int(w.size),
           "min_real_1_plus_H": float(a.min()), "integrator_pole_at_1": True}
    lin_ok, rho1 = _schur(loop, loop.gain)
    out["linear_loop_stable"] = lin_ok
    out["linear_spectral_radius"] = rho1
    if impossible or eps_min >= 1.0:
        out["certified"] = False
        out["reason"] = "no sector [eps, 1] with eps < 1 satisfies the frequency condition"
        return out
    # b = Re H + |H|^2 >= -1/4 for every H, so min(a) > 0 makes a + eps b > 0 for every
    # eps < 4 min(a): then every sector [eps, 1], eps > 0, passes the frequency condition and
    # the loop at gain 1 (in every such sector) is the stable member the criterion needs.
    every_eps = bool(not np.any(bad) and a.min() > 0)
    eps = EPS_PROBE if every_eps else eps_min * EPS_SLACK
    eps_ok, rho_e = _schur(loop, eps * loop.gain)
    freq_ok = bool(np.all(a + eps * b > 0))
    umax = min(abs(float(v.u_max)), abs(float(v.u_min)))
    # the proof: the frequency condition as positivity of a polynomial on [-1, 1] (root
    # isolation), the k-loops' stability from the exact interval (certified bounds)
    from . import exact_range as er
    cert = certify_frequency_condition(params, delay, 0.0 if every_eps else eps)
    gi = er.gain_interval(params, "velocity" if delay == "none" else "velocity.with_delay")
    kp = float(v.kp)
    lin_cert = gi.contains(kp) and all(m in er.METHODS for m in gi.methods if m)
    eps_cert = every_eps or gi.contains(eps * kp)
    out.update(sector=[0.0 if every_eps else eps, 1.0], sector_open_at_lower_end=every_eps,
               every_eps_above_zero=every_eps, eps_checked=eps, eps_loop_stable=eps_ok,
               eps_loop_spectral_radius=rho_e, frequency_condition=freq_ok,
               checked_numerically=bool(eps_ok and freq_ok and lin_ok),
               certified=bool(cert["certified"] and lin_cert and eps_cert),
               **({"certificate": cert["certificate"]} if cert["certified"] and lin_cert and eps_cert else {}),
               certificate_method=(cert["method"] + ("; the loop at the configured gain" +
                                   ("" if every_eps else " and at eps times it") +
                                   " inside the exact stable interval" if lin_cert and eps_cert else
                                   "; the loop's stability not certified")),
               max_unsaturated_u=None if every_eps else umax / eps,
               u_limits=[float(v.u_min), float(v.u_max)])
    # the sector [0, 1] is not certifiable: the loop at gain 0 keeps the integrator pole
    zero_loop_rho = float(np.max(np.abs(loop.poles(1e-9 * loop.gain))))
    out["gain_zero_spectral_radius"] = zero_loop_rho
    out["sector_0_1_certified"] = False
    return out


def _crossovers(H, T: float) -> list:
    w = _freq_grid(T)
    mag = np.abs(_resp(H, w, T)) - 1.0
    out = []
    f = lambda x: abs(_resp(H, np.array([x]), T)[0]) - 1.0
    for i in np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]:
        wc = brentq(f, w[i], w[i + 1], xtol=1e-12)
        ph = math.degrees(np.angle(_resp(H, np.array([wc]), T)[0]))
        pm = (ph + 180.0) % 360.0
        out.append({"w_c": wc, "phase_margin_deg": pm, "delay_margin_s": math.radians(pm) / wc})
    return out


def delay_margin(params: Params, *, eigen_check: bool = True) -> dict:
    """Delay margin of the velocity loop; optional eigenvalue cross-check."""
    v = params.velocity
    T = float(v.sample_time)
    out = {}
    for name in ("none", "exact"):
        loop = loops.velocity_loop(params, delay=name)
        H = _H(loop)
        gm, pm, sm, wpc, wgc, wms = ct.stability_margins(H)
        xs = _crossovers(H, T)
        dm_pc = math.radians(pm) / wgc if (np.isfinite(pm) and wgc and np.isfinite(wgc)) else None
        dm_all = min((x["delay_margin_s"] for x in xs), default=None)
        out[name] = {"loop": loop.name, "gain_margin": None if not np.isfinite(gm) else float(gm),
                     "phase_margin_deg": float(pm), "crossover_rad_s": float(wgc),
                     "phase_crossover_rad_s": None if not np.isfinite(wpc) else float(wpc),
                     "stability_margin": float(sm),
                     "delay_margin_s": dm_pc, "crossovers": xs, "delay_margin_all_crossovers_s": dm_all}
    configured = float(v.delay)
    total = out["none"]["delay_margin_all_crossovers_s"]
    res = {"delay_s": configured, "without_delay": out["none"], "with_delay": out["exact"],
           "largest_total_delay_s": total,
           "remaining_margin_s": out["exact"]["delay_margin_all_crossovers_s"]}
    rel = float(v.delay_rel_uncertainty)
    res["delay_range_s"] = [configured * (1 - rel), configured * (1 + rel)]
    res["delay_range_within_margin"] = bool(total is not None and configured * (1 + rel) < total)
    if eigen_check and total is not None:
        res["eigen_check"] = _eigen_delay_margin(params, total)
        ec = res["eigen_check"]
        res["eigen_check"]["agrees_within_one_sample"] = bool(
            ec["critical_delay_s"] is not None and abs(ec["critical_delay_s"] - total) <= T)
    return res


def _rho_at(params: Params, d: float) -> float:
    q = params.with_overrides({"velocity.delay": float(d)})
    return float(np.max(np.abs(loops.velocity_loop(q, delay="exact").poles())))


def _eigen_delay_margin(params: Params, estimate: float) -> dict:
    """First delay at which velocity_loop (delay kept exactly) loses Schur stability:
    a scan in steps of 0.25 s up to 1.5 x the estimate, then bisection to 1e-3 s."""
    T = float(params.velocity.sample_time)
    step = 0.25
    grid = np.arange(0.0, 1.5 * estimate + step, step)
    prev = 0.0
    crit = None
    for d in grid:
        if _rho_at(params, d) >= 1.0:
            lo, hi = prev, float(d)
            while hi - lo > 1e-3:
                mid = 0.5 * (lo + hi)
                if _rho_at(params, mid) >= 1.0:
                    hi = mid
                else:
                    lo = mid
            crit = 0.5 * (lo + hi)
            break
        prev = float(d)
    return {"critical_delay_s": crit, "scan_step_s": step, "scan_max_s": float(grid[-1]), "sample_time_s": T,
            "method": "max |eig| of velocity_loop(delay='exact') with velocity.delay overridden"}


ANTI_WINDUP = (
    "The linear analyses treat saturation as a gain in a sector [eps, 1]; they cannot follow the "
    "integrator state while the actuator is saturated. Conditional integration (Eq. 14) freezes e "
    "in the integral when the output is saturated, the integral is beyond its limits and the error "
    "would drive it further, so the integral stays bounded by ui_min/ui_max even when the reference "
    "is out of reach (|r| > Gv(0) u_max) or the saturation is deep (sat(u)/u -> 0): exactly the "
    "eps -> 0 regime that no sector [eps, 1] result covers. Proving that the saturated loop with CI "
    "returns to the linear region needs a hybrid/reset-system argument (or simulation); the "
    "circle-criterion result here is regional and does not include CI.")


def analyze_velocity_saturation(params: Params, *, eigen_check: bool = True) -> dict:
    """Absolute stability of the velocity PID with actuator saturation and the delay margin.

    Keys: ``circle`` {"none": ..., "exact": ...} (sector, eps_min, certified,
    max_unsaturated_u, sector_0_1_certified, ...), ``delay_margin`` (delay_s,
    largest_total_delay_s, remaining_margin_s, without_delay, with_delay, eigen_check,
    delay_range_within_margin), ``proved`` / ``not_proved`` (sentences), ``anti_windup``.
    """
    circ = {d: circle_criterion(params, d) for d in ("none", "exact")}
    dm = delay_margin(params, eigen_check=eigen_check)
    proved, not_proved = [], []
    numeric = []
    for d, c in circ.items():
        if c.get("certified") or c.get("checked_numerically"):
            how = (f"circle criterion, {c['certificate_method']}" if c.get("certified") else
                   f"circle criterion on a grid of {c['grid_points']} frequencies (numerical: "
                   f"{c.get('certificate_method', 'no certificate')})")
            if c["every_eps_above_zero"]:
                text = (f"delay {d}: absolute stability for every nonlinearity in every sector [eps, 1], "
                        f"eps > 0 ({how}; min Re(1 + H) = {c['min_real_1_plus_H']:.4g} > 0 on the grid, so "
                        f"a + eps b > 0 for eps < {4 * c['min_real_1_plus_H']:.4g}); saturation at "
                        f"+/-{c['u_limits'][1]:g} is in [eps, 1] while |u| <= {c['u_limits'][1]:g}/eps: any "
                        f"finite saturation depth, but not uniformly (the guaranteed decay vanishes as eps -> 0)")
            else:
                text = (f"delay {d}: absolute stability for every nonlinearity in the sector "
                        f"[{c['sector'][0]:.4g}, 1] ({how}); saturation at +/-{c['u_limits'][1]:g} lies in it "
                        f"while |u| <= {c['max_unsaturated_u']:.4g}")
            (proved if c.get("certified") else numeric).append(text)
        else:
            not_proved.append(f"delay {d}: no sector [eps, 1] certified ({c.get('reason', '')})")
    not_proved.append("the sector [0, 1] (global absolute stability with saturation): impossible with the "
                      "integrator pole at z = 1 (loop at gain 0: spectral radius "
                      f"{circ['none']['gain_zero_spectral_radius']:.6g})")
    not_proved.append("that trajectories stay in |u| <= u_max/eps (needs an invariant-set argument)")
    if dm["largest_total_delay_s"] is not None:
        numeric.append(f"delay margin: the loop tolerates a total input delay up to "
                      f"{dm['largest_total_delay_s']:.4g} s (phase margin "
                      f"{dm['without_delay']['phase_margin_deg']:.4g} deg at {dm['without_delay']['crossover_rad_s']:.4g} rad/s"
                      f" without the delay); with the {dm['delay_s']:g} s delay kept, "
                      f"{dm['remaining_margin_s']:.4g} s remain")
    return {"circle": circ, "delay_margin": dm, "proved": proved, "checked_numerically": numeric,
            "not_proved": not_proved, "anti_windup": ANTI_WINDUP}
