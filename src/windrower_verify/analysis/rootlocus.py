"""Root loci (python-control ``root_locus_map``) and figures in the style of Figs. 5 and 10.

Computing is separate from drawing: :func:`locus` returns the data, :func:`plot_root_locus`
draws it: open-loop poles (x), zeros (o), the closed-loop poles at the configured gain
(triangles), the unit circle, the constant-damping curve of the specification, and the
poles at each stability bound marked with their gain.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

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


def locus(params: Params, name: str, n: int = 1500) -> Locus:
    entry = catalogue.get(name)
    model = entry.loop_model(params)
    gi = exact_range.gain_interval(entry.params_for(params), entry.model_name)
    top = (gi.upper if gi.upper else 10 * model.gain) * 1.6
    top = max(top, 2 * model.gain)
    gains = np.unique(np.concatenate([[0.0], np.geomspace(top * 1e-5, top, n), [model.gain]]))
    L = model.open_loop(1.0)
    data = ct.root_locus_map(L, gains)
    loci = np.asarray(data.loci)
    bounds = []
    for g, kind in ((gi.lower, gi.boundary_kinds[0]), (gi.upper, gi.boundary_kinds[1])):
        if g is not None and g > 0:
            bounds.append((float(g), np.asarray(model.char_poles(g)), f"{model.gain_key.split('.')[-1]} = {g:.4g}"))
    tf = ct.tf(L)
    zeta = params.specs.current_damping if name.startswith("current") else params.specs.cylinder_damping
    return Locus(name, model.title, model.gain_key, model.gain, model.dt, gains, loci,
                 np.asarray(tf.poles()), np.asarray(tf.zeros()), np.asarray(model.char_poles()),
                 tuple(bounds), float(zeta))


def _zeta_curve(zeta: float, n: int = 400) -> np.ndarray:
    """z = e^{sT} along s = wn(-zeta + j sqrt(1 - zeta^2)), wn T in [0, pi/sqrt(1-zeta^2)]."""
    th = np.linspace(0, np.pi, n)
    a = zeta / np.sqrt(1 - zeta ** 2)
    return np.exp(-a * th + 1j * th)


def plot_root_locus(params: Params, name: str, path: str | Path, *, zeta_spec: float | None = None) -> Path:
    """Compute and write the root-locus figure of a loop (``.svg`` or ``.png``)."""
    return plot_locus(locus(params, name), path, zeta_spec=zeta_spec)


def plot_locus(lc: Locus, path: str | Path, *, zeta_spec: float | None = None) -> Path:
    """Write the root-locus figure of computed locus data; deterministic bytes."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    if path.suffix not in (".svg", ".png"):
        raise ValueError(f"figure must end in .svg or .png, not {path.name!r}")
    zeta_spec = zeta_spec if zeta_spec is not None else (lc.zeta_spec if lc.zeta_spec is not None else 0.707)
    with matplotlib.rc_context({"svg.hashsalt": "windrower-verify", "font.size": 9, "font.family": "DejaVu Sans"}):
        fig = Figure(figsize=(5.6, 5.2))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        t = np.linspace(0, 2 * np.pi, 721)
        ax.plot(np.cos(t), np.sin(t), color="0.55", lw=0.8, ls="--", label="unit circle")
        zc = _zeta_curve(zeta_spec)
        ax.plot(zc.real, zc.imag, color="0.75", lw=0.7, ls=":")
        ax.plot(zc.real, -zc.imag, color="0.75", lw=0.7, ls=":", label=f"ζ = {zeta_spec:g}")
        for j in range(lc.loci.shape[1]):
            br = lc.loci[:, j]
            ax.plot(br.real, br.imag, color="tab:blue", lw=1.3, label="root locus" if j == 0 else None)
        ax.plot(lc.ol_poles.real, lc.ol_poles.imag, "x", color="k", ms=8, mew=1.6, label="open-loop poles")
        if len(lc.ol_zeros):
            ax.plot(lc.ol_zeros.real, lc.ol_zeros.imag, "o", mfc="none", mec="k", ms=7, mew=1.3, label="open-loop zeros")
        p = lc.poles_at_gain
        key = lc.gain_key.split(".")[-1]
        ax.plot(p.real, p.imag, "^", color="tab:red", ms=8,
                label=f"closed loop, {key} = {lc.gain:g}")
        for g, poles, label in lc.bounds:
            gap = np.abs(np.abs(poles) - 1)
            on = poles[gap <= gap.min() + 1e-6]
            ax.plot(on.real, on.imag, "s", mfc="none", mec="tab:green", ms=8, mew=1.4)
            ax.annotate(f"stability bound\n{label}", (on[0].real, on[0].imag), textcoords="offset points",
                        xytext=(8, 10), fontsize=8, color="tab:green")
        pts = np.concatenate([lc.ol_poles, lc.ol_zeros[np.abs(lc.ol_zeros) < 2], p])
        lim = min(max(1.15, float(np.nanmax(np.abs(pts))) * 1.1), 2.2)
        ax.set_xlim(-lim, lim); ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.axhline(0, color="0.85", lw=0.6); ax.axvline(0, color="0.85", lw=0.6)
        ax.set_xlabel("Real axis"); ax.set_ylabel("Imaginary axis")
        ax.set_title("\n".join(textwrap.wrap(lc.title, 62)), fontsize=8.5)
        ax.legend(loc="lower left", fontsize=7, framealpha=0.9)
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"Date": None} if path.suffix == ".svg" else {"Software": None}
        fig.savefig(path, metadata=meta, dpi=130)
    return path


def loop_name(params: Params, loop: str, *, branch: int | None = None, region: str | None = None,
              variant: str = "paper") -> str:
    """The catalogue name of a loop chosen on the command line (:func:`catalogue.choose`)."""
    return catalogue.choose(loop, branch=branch, region=region, variant=variant).name
