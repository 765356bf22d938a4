"""Textbook reference systems the tests share, each with its published answer and source.

Closed forms only (numpy/math, no project code): a test compares the suite's machinery
against these, so they must not be computed by the code under test.  Polynomials are
coefficient lists, highest power first (numpy's order) unless a name says otherwise.

Sources
-------
[FPW]  G. F. Franklin, J. D. Powell, M. L. Workman, *Digital Control of Dynamic Systems*,
       3rd ed., Addison-Wesley 1998, Ch. 4 (the ZOH equivalent G(z) = (1 - z^-1) Z{G(s)/s}).
[Oga]  K. Ogata, *Discrete-Time Control Systems*, 2nd ed., Prentice Hall 1995, Ch. 4
       (stability in the z plane, Jury's test; the ZOH 1/(s(s+1)) example at T = 1 s).
[AW]   K. J. Astrom, B. Wittenmark, *Computer-Controlled Systems*, 3rd ed., Prentice Hall
       1997, Sec. 3.2 (Jury's criterion; second order: |a0| < 1, 1 + a1 + a0 > 0, 1 - a1 + a0 > 0).
[FPE]  G. F. Franklin, J. D. Powell, A. Emami-Naeini, *Feedback Control of Dynamic
       Systems*, Sec. 3.6 (Routh's criterion) and Sec. 3.3 (second-order step response).
"""

from __future__ import annotations

import math


def zoh_first_order(k: float, a: float, T: float) -> tuple[list, list]:
    """ZOH of k a/(s + a) at sample time T [FPW Ch. 4]: k (1 - p)/(z - p), p = e^{-aT}.

    Returns (num, den), highest power first.  The paper's solenoid (Eq. 1) and vehicle
    (Eq. 12, a = 1/tau) are of this form."""
    p = math.exp(-a * T)
    return [k * (1 - p)], [1.0, -p]


def zoh_integrator(k: float, T: float) -> tuple[list, list]:
    """ZOH of k/s at sample time T [FPW Ch. 4]: k T/(z - 1) (the paper's cylinder, Eq. 9)."""
    return [k * T], [1.0, -1.0]


def zoh_double_integrator(T: float) -> tuple[list, list]:
    """ZOH of 1/s^2 at sample time T [FPW Ch. 4]: T^2 (z + 1)/(2 (z - 1)^2)."""
    return [T * T / 2, T * T / 2], [1.0, -2.0, 1.0]


#: [Oga Ch. 4] ZOH of K/(s(s+1)) at T = 1 s: G(z) = K (a z + 1 - 2a)/((z - 1)(z - a)),
#: a = e^-1; Jury: the closed loop is stable for 0 < K < (1 - a)/(1 - 2a) = 2.3922.
OGATA_TYPE1_T = 1.0
OGATA_TYPE1_A = "exp(-1)"                                   # a, as an exact expression
OGATA_TYPE1_K_MAX = (1 - math.exp(-1)) / (1 - 2 * math.exp(-1))


def ogata_type1(a=math.exp(-1)) -> tuple[list, list]:
    """(den, num) of the [Oga] example, highest power first: den (z - 1)(z - a), num a z + 1 - 2a;
    ``a`` may be exact (e.g. ``sympy.exp(-1)``) so that den(1) = 0 holds exactly."""
    return [1, -1 - a, a], [a, 1 - 2 * a]


#: [FPE Sec. 3.6] 1/(s + 1)^3 under unity feedback with gain K: s^3 + 3 s^2 + 3 s + 1 + K;
#: Routh: stable for -1 < K < 8 (3 * 3 > 1 + K), i.e. gain margin 8.
TRIPLE_POLE_DEN = [1.0, 3.0, 3.0, 1.0]
TRIPLE_POLE_K_RANGE = (-1.0, 8.0)


def jury_second_order(a1: float, a0: float) -> bool:
    """Jury's test for z^2 + a1 z + a0 [AW Sec. 3.2]: both roots inside the unit circle
    iff |a0| < 1, 1 + a1 + a0 > 0 and 1 - a1 + a0 > 0."""
    return abs(a0) < 1 and 1 + a1 + a0 > 0 and 1 - a1 + a0 > 0


def second_order_overshoot(zeta: float) -> float:
    """Step overshoot (fraction) of wn^2/(s^2 + 2 zeta wn s + wn^2), 0 < zeta < 1 [FPE
    Sec. 3.3]: exp(-pi zeta / sqrt(1 - zeta^2))."""
    return math.exp(-math.pi * zeta / math.sqrt(1 - zeta * zeta))
