"""The claims ledger's vocabulary: the verdicts and their one order, a claim of
``spec/claims.toml``, a verdict record, and printed numbers with their precision.

Verdicts:
  reproduced                       holds within the printed precision
  reproduced-with-interpretation   holds once a documented reading is adopted
  discrepancy                      does not hold as printed; the note says by how much
  not-checkable                    the paper gives too little; the note says what is missing

:data:`ORDER` is the one order every table uses (worst first).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from decimal import Decimal
from importlib import resources

REPRODUCED = "reproduced"
INTERPRETED = "reproduced-with-interpretation"
DISCREPANCY = "discrepancy"
NOT_CHECKABLE = "not-checkable"
VERDICTS = (REPRODUCED, INTERPRETED, DISCREPANCY, NOT_CHECKABLE)
#: The one order of verdicts in every table and count: worst first.
ORDER = (DISCREPANCY, NOT_CHECKABLE, INTERPRETED, REPRODUCED)
RANK = {v: i for i, v in enumerate(ORDER)}


@dataclass(frozen=True)
class Claim:
    id: str
    source: str
    kind: str
    printed: str


@dataclass(frozen=True)
class Verdict:
    verdict: str
    paper: str
    computed: str
    note: str

    def __post_init__(self):
        if self.verdict not in VERDICTS:
            raise ValueError(f"unknown verdict {self.verdict!r}")


def load_claims() -> list[Claim]:
    text = resources.files("windrower_verify").joinpath("spec/claims.toml").read_text(encoding="utf-8")
    return [Claim(c["id"], c["source"], c["kind"], c["printed"]) for c in tomllib.loads(text)["claim"]]


# --------------------------------------------------------------------------- precision

@dataclass(frozen=True)
class Printed:
    """A printed decimal and the interval its digits stand for (rounding, or truncation)."""

    text: str

    @property
    def value(self) -> float:
        return float(self.text)

    @property
    def half_ulp(self) -> float:
        exp = Decimal(self.text).as_tuple().exponent
        return 0.5 * 10.0 ** exp

    @property
    def ulp(self) -> float:
        return 2 * self.half_ulp

    def rounds_to(self, x: float) -> bool:
        """x prints as this text when rounded (interval [v - ulp/2, v + ulp/2])."""
        return abs(x - self.value) <= self.half_ulp + 1e-12

    def truncates_to(self, x: float) -> bool:
        """x prints as this text when its further digits are cut off (towards zero)."""
        v = self.value
        if v >= 0:
            return v - 1e-12 <= x < v + self.ulp
        return v - self.ulp < x <= v + 1e-12

    def interval(self) -> tuple[float, float]:
        return (self.value - self.half_ulp, self.value + self.half_ulp)

    def describe(self) -> str:
        lo, hi = self.interval()
        return f"{self.text} (i.e. {lo:.10g}..{hi:.10g})"


def printed(text: str) -> Printed:
    return Printed(text)


