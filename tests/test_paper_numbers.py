"""The paper's printed numbers, checked to their printed precision (0.27 means 0.265..0.275).

Each row cites where the paper prints it.  The values are computed from the shipped
design under the readings documented in paper.toml and the claims ledger.

Two rows are **calibration rows**, not reproductions: the loop gains the paper does not print
are inferred from them (current.plant_gain from 0 < Kpi < 56, cylinder.plant.ka1 from
0 < Kcp < 808), so they hold by construction and check only that the inference is still in
place.  Every other row is a reproduction: a printed number predicted from the inference.
"""

import math

import numpy as np
import pytest

from windrower_verify.analysis import exact_range as er
from windrower_verify.analysis import poles as pa
from windrower_verify.analysis.rootlocus import model_for
from windrower_verify.claims import printed


def upper(p):
    p = np.asarray(p)
    c = p[p.imag > 1e-12]
    return c[np.argmax(np.abs(c))]


# (section, quote, quantity, printed text)
TABLE = [
    ("Sec. 2.3", "The system is stable when 0 < Kpi < 56", lambda P: er.gain_interval(P, "current").upper, "56"),
    ("Sec. 2.3 / Fig. 5", "closed-loop poles ... at z = 0.27 +/- j0.25 (real part)",
     lambda P: upper(model_for(P, "current").poles()).real, "0.27"),
    ("Sec. 2.3 / Fig. 5", "closed-loop poles ... at z = 0.27 +/- j0.25 (imaginary part)",
     lambda P: upper(model_for(P, "current").poles()).imag, "0.25"),
    ("Sec. 2.3", "The closed current loop has a 5% settling time of 0.03 s",
     lambda P: pa.analyze_poles(model_for(P, "current")).settling_time_5pct, "0.03"),
    ("Sec. 2.3", "... 5% settling time of 0.03 s (simulated linear step)",
     lambda P: pa.analyze_poles(model_for(P, "current")).step.settling_time_5pct, "0.03"),
    ("Sec. 2.5.1", "The system is stable when 0 < Kcp < 808",
     lambda P: er.gain_interval(P, "cylinder.branch1.A").upper, "808"),
    ("Fig. 10", "closed loop poles at z = 0.85 +/- j0.13 when K = 35.1 (real)",
     lambda P: upper(model_for(P, "cylinder.branch1.A").poles()).real, "0.85"),
    ("Fig. 10", "closed loop poles at z = 0.85 +/- j0.13 when K = 35.1 (imaginary)",
     lambda P: upper(model_for(P, "cylinder.branch1.A").poles()).imag, "0.13"),
    ("Sec. 2.4", "Control specifications include a 1 s 5% settling time",
     lambda P: pa.analyze_poles(model_for(P, "cylinder.branch1.A")).settling_time_5pct, "1"),
    ("Sec. 2.6", "closed-loop poles ... z = {-0.44, 0.96 +/- 0.017} (real pole)",
     lambda P: min(model_for(P, "velocity").poles().real), "-0.44"),
    ("Sec. 2.6", "closed-loop poles ... z = {-0.44, 0.96 +/- 0.017} (pair, real part)",
     lambda P: upper(model_for(P, "velocity").poles()).real, "0.96"),
]


#: Printed statements the unprinted plant gains were inferred from (see the module docstring).
CALIBRATION = {"The system is stable when 0 < Kpi < 56", "The system is stable when 0 < Kcp < 808"}


@pytest.mark.parametrize("section,quote,quantity,text", TABLE,
                         ids=[("calibration: " if r[1] in CALIBRATION else "reproduction: ") + r[1][:50] for r in TABLE])
def test_printed_number(params, section, quote, quantity, text):
    p = printed(text)
    value = quantity(params)
    lo, hi = p.interval()
    assert lo - 1e-12 <= value <= hi + 1e-12, f"{section}: '{quote}': computed {value}, printed {p.describe()}"


def test_velocity_pair_imaginary_part_truncates_not_rounds(params):
    """Sec. 2.6 prints 0.017; at Ts = 0.05 s the pair's imaginary part is 0.0177:
    0.017 by truncation, 0.018 by rounding (tolerance: the printed last digit)."""
    im = upper(model_for(params, "velocity").poles()).imag
    assert printed("0.017").truncates_to(im) and not printed("0.017").rounds_to(im)
    assert 0.0176 < im < 0.0178


def test_printed_damping_disagrees_with_printed_current_poles():
    """Sec. 2.3 prints damping 0.707 and poles 0.27 +/- j0.25 at T = 0.01 s; the poles
    give zeta = 0.80 (z = e^{sT}), outside 0.707 +/- 0.0005 by two orders of magnitude."""
    zeta = pa.damping_ratio(complex(0.27, 0.25), 0.01)
    assert 0.79 < zeta < 0.81
    assert not printed("0.707").rounds_to(zeta)


def test_filter_attenuation_at_nyquist(params):
    """Sec. 2.3: '-15 dB at 50 Hz'. Computed: -14.02 dB for Gf alone (a discrepancy,
    tolerance +/-0.5 dB), -15.47 dB for Gs Gf."""
    from windrower_verify.models import plants
    w = 2 * math.pi * 50
    att = 20 * math.log10(abs(plants.antialias_filter(params)(1j * w)))
    assert -14.03 < att < -14.01 and not printed("-15").rounds_to(att)
