"""Root loci (python-control ``root_locus_map``): the data of the figures of Figs. 5 and 10.

Computing only: :func:`locus` returns a frozen :class:`Locus` (the branches, open-loop
poles and zeros, the closed-loop poles at the configured gain and at each stability bound);
:mod:`windrower_verify.figures.rootlocus` draws it.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from .. import catalogue
from ..config import Params
from ..models import loops
from . import exact_range


@dataclass(frozen=True)
class Locus:
    name: str
    title: str
    gain_key: str
    gain: float
    dt: float
    gains: np.ndarray
    loci: np.ndarray          # [len(gains), n] closed-loop poles
    ol_poles: np.ndarray
    ol_zeros: np.ndarray
    poles_at_gain: np.ndarray
    bounds: tuple             # ((gain, poles ndarray, label), ...)
    zeta_spec: float | None = None  # the damping specification drawn as a curve

    def to_dict(self) -> dict:
        """JSON-ready (complex numbers as [re, im] pairs); :meth:`from_dict` inverts it."""
        def pairs(z):
            return [[float(complex(x).real), float(complex(x).imag)] for x in np.ravel(z)]
        return {"name": self.name, "title": self.title, "gain_key": self.gain_key, "gain": float(self.gain),
                "dt": float(self.dt), "gains": [float(g) for g in self.gains],
                "loci": [pairs(row) for row in self.loci], "ol_poles": pairs(self.ol_poles),
                "ol_zeros": pairs(self.ol_zeros), "poles_at_gain": pairs(self.poles_at_gain),
                "bounds": [[float(g), pairs(p), str(lbl)] for g, p, lbl in self.bounds],
                "zeta_spec": self.zeta_spec}

    @classmethod
    def from_dict(cls, d) -> "Locus":
        def cplx(ps):
            return np.array([complex(re, im) for re, im in ps], dtype=complex)
        return cls(d["name"], d["title"], d["gain_key"], d["gain"], d["dt"], np.asarray(d["gains"], dtype=float),
                   np.array([cplx(row) for row in d["loci"]], dtype=complex), cplx(d["ol_poles"]),
                   cplx(d["ol_zeros"]), cplx(d["poles_at_gain"]),
                   tuple((g, cplx(p), lbl) for g, p, lbl in d["bounds"]), d.get("zeta_spec"))


def model_for(params: Params, name: str) -> loops.LoopModel:
    """The loop model of a catalogue name (:func:`windrower_verify.catalogue.get`)."""
    return catalogue.get(name).loop_model(params)


#: Resolution of the locus: between consecutive gains no branch moves farther in the
#: z-plane than ``STEP_FRACTION`` of its distance to the nearest marked point (an
#: open-loop pole or zero, a closed-loop pole at the configured gain), and never farther
#: than ``MAX_STEP`` nor (where it is that close) needs to be nearer than ``MIN_STEP``;
#: a branch turns by at most ``MAX_TURN`` radians between segments longer than an eighth of
#: that step.  ``MAX_POINTS`` caps the gains.
MAX_STEP, MIN_STEP, STEP_FRACTION = 0.02, 0.0015, 0.1
MAX_TURN = np.radians(12.0)
MAX_POINTS = 2400
#: The gain range extends (by doublings, at most ``MAX_EXTENSION`` times the range the
#: bounds give) until each finite zero in view has a branch within ``ZERO_TOL`` of it.
ZERO_TOL = 0.01
MAX_EXTENSION = 1e4


def view_limit(ol_poles, ol_zeros, poles_at_gain) -> float:
    """Half-width of the square z-plane view of a locus figure: the unit circle, the poles,
    the zeros within |z| < 2 and the closed-loop poles, with a margin (at most 2.2)."""
    z = np.asarray(ol_zeros, dtype=complex)
    pts = np.concatenate([np.asarray(ol_poles, dtype=complex), z[np.abs(z) < 2],
                          np.asarray(poles_at_gain, dtype=complex)])
    return float(min(max(1.15, float(np.nanmax(np.abs(pts))) * 1.1), 2.2))


def step_limit(z, features, view: float) -> np.ndarray:
    """The largest step allowed at locus points ``z`` (see :data:`MAX_STEP`)."""
    z = np.asarray(z, dtype=complex)
    f = np.asarray(features, dtype=complex)
    d = np.min(np.abs(z[..., None] - f), axis=-1) if f.size else np.full(z.shape, np.inf)
    return np.clip(STEP_FRACTION * d, MIN_STEP, MAX_STEP)


def clip_to_view(z, view: float) -> np.ndarray:
    """Locus points outside the disc of radius ``view * sqrt(2)`` (the view's corners)
    moved radially onto it: steps out of sight need no refinement."""
    z = np.asarray(z, dtype=complex)
    r = view * np.sqrt(2.0)
    a = np.abs(z)
    return np.where(a > r, z * (r / np.where(a > 0, a, 1.0)), z)


def _features(ol_poles, ol_zeros, design, view) -> np.ndarray:
    f = np.concatenate([np.asarray(ol_poles, complex), np.asarray(ol_zeros, complex), np.asarray(design, complex)])
    return f[np.isfinite(f) & (np.abs(f) < 2 * view)]


def locus_steps(loci, features, view: float) -> tuple[np.ndarray, np.ndarray]:
    """Per gain interval: the largest branch step in view and the step allowed there."""
    c = clip_to_view(loci, view)
    step = np.abs(np.diff(c, axis=0))
    allowed = np.minimum(step_limit(c[:-1], features, view), step_limit(c[1:], features, view))
    return step, allowed


#: Leading numerator coefficients below this fraction of the largest are the round-off of
#: python-control's state-space to transfer-function conversion, not a zero: a loop whose
#: delay is a whole number of samples has num = [2.7e-15, -3.7e-15, 4.7e-16, 3.09, -5.82, 2.74],
#: whose three "zeros" at |z| ~ 1e5 are cube roots of noise (they moved from 1.9e5 to 1.05e5
#: between two dependency sets and drew a marker 22000 px outside the figure).
NEGLIGIBLE_COEFFICIENT = 1e-12


def open_loop_polynomials(L) -> tuple[np.ndarray, np.ndarray]:
    """(numerator, denominator) of a SISO loop in descending powers of z, each without
    leading coefficients that are zero or negligible (:data:`NEGLIGIBLE_COEFFICIENT`,
    relative to the polynomial's largest coefficient)."""
    tf = ct.tf(L)

    def trimmed(c):
        c = np.atleast_1d(np.asarray(c, dtype=float))
        scale = float(np.max(np.abs(c))) if c.size and np.all(np.isfinite(c)) else 0.0
        k = 0
        while k < c.size - 1 and abs(c[k]) <= NEGLIGIBLE_COEFFICIENT * scale:
            k += 1
        return c[k:]
    return trimmed(tf.num[0][0]), trimmed(tf.den[0][0])


def open_loop_zeros(L) -> np.ndarray:
    """The finite zeros of a SISO loop: the roots of its trimmed numerator
    (:func:`open_loop_polynomials`); zeros at infinity are not listed."""
    num, _ = open_loop_polynomials(L)
    return np.roots(num) if num.size > 1 else np.zeros(0, dtype=complex)


def _branches(L):
    """``gains -> loci`` for the refinement passes: the roots of den + k num for a batch of
    gains from one stacked eigenvalue call (companion matrices, as ``numpy.roots`` builds
    them), sorted into branches the way python-control's root locus sorts them (each root
    to the nearest free branch of the previous gain).  The final locus is python-control's
    (``root_locus_map``); this only chooses where to insert gains, several times faster.
    None when the leading coefficient can vanish (a biproper loop): python-control then."""
    num, den = open_loop_polynomials(L)
    n = den.size - 1
    if n < 1 or num.size > n or not np.all(np.isfinite(num)) or not np.all(np.isfinite(den)):
        return None
    num = np.concatenate([np.zeros(n + 1 - num.size), num])

    def loci(gains):
        g = np.asarray(gains, dtype=float)
        P = den[None, :] + g[:, None] * num[None, :]
        C = np.zeros((g.size, n, n))
        C[:, 0, :] = -P[:, 1:] / P[:, :1]
        if n > 1:
            C[:, np.arange(1, n), np.arange(n - 1)] = 1.0
        R = np.sort(np.linalg.eigvals(C), axis=1)
        out = np.empty_like(R)
        out[0] = R[0]
        for i in range(1, g.size):
            prev, free = out[i - 1], list(range(n))
            for elem in R[i]:
                j = int(np.argmin(np.abs(elem - prev[free])))
                out[i, free.pop(j)] = elem
        return out
    return loci


def refine_gains(L, gains, features, view: float, *, max_points: int = MAX_POINTS,
                 with_loci: bool = False):
    """Insert gains where a branch steps farther than :func:`step_limit` or turns by more
    than :data:`MAX_TURN` (python-control's ``root_locus_map`` gives the branches), until
    none does or ``max_points`` is reached.  An interval whose step exceeds the allowed one
    ``r`` times gets ``ceil(r) - 1`` gains (at most 7) spaced geometrically in one pass,
    so that few passes are needed; ``with_loci`` also returns the last pass's branches."""
    gains = np.unique(np.asarray(gains, dtype=float))
    fast = _branches(L)
    loci = None
    for _ in range(60):
        loci = fast(gains) if fast is not None else np.asarray(ct.root_locus_map(L, gains).loci)
        step, allowed = locus_steps(loci, features, view)
        ratio = (step / allowed).max(axis=1)
        bad = ratio > 1
        c = clip_to_view(loci, view)
        seg = np.diff(c, axis=0)
        a, b = seg[:-1], seg[1:]
        long_ = (np.abs(a) > allowed[:-1] / 8) & (np.abs(b) > allowed[1:] / 8)
        with np.errstate(invalid="ignore", divide="ignore"):
            turn = np.abs(np.angle(b / np.where(a == 0, 1, a)))
        turned = np.any(long_ & (turn > MAX_TURN), axis=1)
        bad[:-1] |= turned
        bad[1:] |= turned
        lo, hi = gains[:-1], gains[1:]
        bad &= (hi - lo) > 1e-10 * np.maximum(hi, 1e-300)
        idx = np.flatnonzero(bad)
        room = max_points - gains.size
        if idx.size == 0 or room <= 0:
            break
        if idx.size > room:  # the largest excess first
            idx = np.sort(idx[np.argsort(-ratio[idx], kind="stable")[:room]])
        pieces = np.clip(np.ceil(np.where(ratio[idx] > 1, ratio[idx], 2.0)), 2, 8).astype(int)
        new = []
        for i, m in zip(idx, pieces):
            l, h = lo[i], hi[i]
            t = np.arange(1, m) / m
            new.append(l * (h / l) ** t if l > 0 else h * t)
        new = np.concatenate(new)
        if gains.size + new.size > max_points:
            new = new[: max_points - gains.size]
        gains = np.unique(np.concatenate([gains, new]))
        loci = None
    if loci is None or fast is not None:  # the locus itself is python-control's
        loci = np.asarray(ct.root_locus_map(L, gains).loci)
    return (gains, loci) if with_loci else gains


def gain_top(L, top: float, zeros, view: float) -> float:
    """The largest gain of the locus: ``top`` doubled until every finite zero in view has a
    closed-loop pole within :data:`ZERO_TOL` and every other closed-loop pole has left the
    view (at most ``top * MAX_EXTENSION``)."""
    z = np.asarray(zeros, dtype=complex)
    r = view * np.sqrt(2.0)
    z = z[np.isfinite(z) & (np.abs(z) < r)]
    limit = top * MAX_EXTENSION
    k = top
    while k < limit:
        poles = np.asarray(ct.root_locus_map(L, [k]).loci)[0]
        near = np.zeros(poles.shape, bool)
        for zz in z:
            near[np.argmin(np.abs(poles - zz) + 1e9 * near)] = True
        reached = all(np.min(np.abs(poles - zz)) <= ZERO_TOL for zz in z)
        if reached and np.all(near | (np.abs(poles) > r)):
            break
        k *= 2.0
    return float(min(k, limit))


def locus(params: Params, name: str, n: int = 300, *, max_points: int = MAX_POINTS) -> Locus:
    """The root locus of a catalogue loop: ``n`` log-spaced gains up to 1.6 times the upper
    stability bound (10 times the gain without one), extended until the branches reach the
    finite zeros (:func:`gain_top`), then refined (:func:`refine_gains`)."""
    entry = catalogue.get(name)
    model = entry.loop_model(params)
    gi = exact_range.gain_interval(entry.params_for(params), entry.model_name)
    top = (gi.upper if gi.upper else 10 * model.gain) * 1.6
    top = max(top, 2 * model.gain)
    L = model.open_loop(1.0)
    import warnings
    from scipy.signal import BadCoefficients
    with warnings.catch_warnings():  # ss -> tf leaves a ~1e-17 leading numerator coefficient (plants.zoh)
        warnings.simplefilter("ignore", BadCoefficients)
        tf = ct.tf(L)
        ol_poles, ol_zeros = np.asarray(tf.poles()), np.asarray(open_loop_zeros(L), dtype=complex)
    design = np.asarray(model.char_poles())
    view = view_limit(ol_poles, ol_zeros, design)
    end = gain_top(L, top, ol_zeros, view)
    per_decade = n / 5.0
    extra = max(int(np.ceil(per_decade * np.log10(end / top))), 0)
    gains = np.concatenate([[0.0], np.geomspace(top * 1e-5, top, n), np.geomspace(top, end, extra + 1),
                            [model.gain]])
    gains, loci = refine_gains(L, gains, _features(ol_poles, ol_zeros, design, view), view, max_points=max_points,
                               with_loci=True)
    bounds = []
    for g, kind in ((gi.lower, gi.boundary_kinds[0]), (gi.upper, gi.boundary_kinds[1])):
        if g is not None and g > 0:
            bounds.append((float(g), np.asarray(model.char_poles(g)), f"{model.gain_key.split('.')[-1]} = {g:.4g}"))
    zeta = params.specs.current_damping if name.startswith("current") else params.specs.cylinder_damping
    return Locus(name, model.title, model.gain_key, model.gain, model.dt, np.asarray(gains, dtype=float), loci,
                 ol_poles, ol_zeros, design, tuple(bounds), float(zeta))


def loop_name(params: Params, loop: str, *, branch: int | None = None, region: str | None = None,
              variant: str = "paper") -> str:
    """The catalogue name of a loop chosen on the command line (:func:`catalogue.choose`)."""
    return catalogue.choose(loop, branch=branch, region=region, variant=variant).name


# --------------------------------------------------------------------------- inside the cascade

#: The loop each family's gain is drawn beside inside the cascade (the hardware models the
#: lifted cascade contains, :func:`windrower_verify.analysis.cascade.loop_entries`).
CASCADE_LOOPS = {"current": "current.with_filter", "velocity": "velocity.with_delay"}


def _sorted_branches(R: np.ndarray) -> np.ndarray:
    """Eigenvalues per gain (rows) sorted into continuous branches (each root to the nearest
    free branch of the previous gain, as :func:`_branches`)."""
    out = np.empty_like(R)
    out[0] = np.sort_complex(R[0])
    n = R.shape[1]
    for i in range(1, R.shape[0]):
        prev, free = out[i - 1], list(range(n))
        for elem in R[i]:
            j = int(np.argmin(np.abs(elem - prev[free])))
            out[i, free.pop(j)] = elem
    return out


def cascade_locus(params: Params, name: str, n: int = 300) -> Locus:
    """The locus of a catalogue loop's gain inside the lifted cascade
    (:mod:`windrower_verify.analysis.cascade`): the eigenvalues of the lifted matrix on ``n``
    log-spaced gains up to 1.6 times the cascade's upper bound, every other gain as
    configured, on the cascade's frame (z of the frame period).  The cylinder loop's branch and
    region choose the combination; the current and velocity loops are drawn in branch 1,
    region 1A."""
    from . import cascade as ca
    entry = catalogue.get(name)
    branch, side = (entry.branch, entry.side) if entry.family == "cylinder" else (1, "A")
    key = entry.gain_key
    at = ca.matrix_of_gain(params, branch, side, key)
    rng = next(g for g in ca.gain_ranges(params, branch, side) if g.gain_key == key)
    k0 = float(params.get_path(key))
    top = 1.6 * (rng.cascade[1] if not rng.empty and rng.cascade[1] else 10 * k0)
    gains = np.unique(np.concatenate([[0.0], np.geomspace(top * 1e-5, top, n), [k0]]))
    R = np.array([np.linalg.eigvals(at(g)) for g in gains])
    loci = _sorted_branches(R)
    frame = ca.lifted_model(params, branch, side).frame
    bounds = []
    for g in rng.cascade if not rng.empty else ():
        if g is not None and g > 0:
            bounds.append((float(g), np.linalg.eigvals(at(g)), f"{key.split('.')[-1]} = {g:.4g}"))
    zeta = params.specs.current_damping if entry.family == "current" else params.specs.cylinder_damping
    title = (f"{key} inside the cascade (branch {branch}, region 1{side}, lifted to {frame:g} s) beside "
             f"the {entry.label} loop alone")
    return Locus(f"cascade.branch{branch}.1{side}.{key}", title, key, k0, frame, gains, loci,
                 np.linalg.eigvals(at(0.0)), np.zeros(0, dtype=complex), np.linalg.eigvals(at(k0)), tuple(bounds),
                 float(zeta))


def on_frame(lc: Locus, frame: float) -> Locus:
    """A locus at sample time ``dt`` drawn on the z-plane of a longer ``frame`` (a whole
    multiple): every pole z becomes z^(frame/dt), the same s-plane point (s = ln z / T)."""
    m = int(round(frame / lc.dt))
    if m == 1:
        return lc
    from dataclasses import replace
    pw = lambda z: np.asarray(z) ** m  # noqa: E731
    return replace(lc, dt=frame, loci=pw(lc.loci), ol_poles=pw(lc.ol_poles), ol_zeros=pw(lc.ol_zeros),
                   poles_at_gain=pw(lc.poles_at_gain),
                   bounds=tuple((g, pw(p), lbl) for g, p, lbl in lc.bounds),
                   title=lc.title + f" (poles raised to the power {m}: the z-plane of {frame:g} s)")


def cascade_pair(params: Params, name: str) -> tuple[Locus, Locus]:
    """The loop's own locus on the cascade's frame and the gain's locus inside the cascade
    (:func:`on_frame`, :func:`cascade_locus`), drawn overlaid by
    :func:`windrower_verify.figures.rootlocus.plot_cascade_pair`."""
    cas = cascade_locus(params, name)
    return on_frame(locus(params, name), cas.dt), cas


def cascade_loop_name(loop: str, *, branch: int | None = None, region: str | None = None) -> str:
    """The catalogue loop whose gain ``rlocus LOOP --variant cascade`` draws."""
    if loop in CASCADE_LOOPS:
        if branch is not None or region is not None:
            raise ValueError("--branch and --region apply to the cylinder loop only; the current and velocity "
                             "loops are drawn inside the cascade in branch 1, region 1A")
        return CASCADE_LOOPS[loop]
    if loop == "cylinder":
        return catalogue.choose("cylinder", branch=branch, region=region).name
    raise ValueError(f"--variant cascade takes a family (current, cylinder, velocity), not {loop!r}")
