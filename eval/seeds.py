"""Statistics across training seeds: is one recipe better than another when each seed's run
is one sample? (The protocol's binomial error says how well one run was measured; the spread
between seeds says how much one run tells about the recipe, and at our budget it is the larger.)

Welch's t compares two recipes' per-run success rates without assuming equal spreads; the
paired t compares them seed by seed, where both were trained with the same seeds (the same
initial weights and training levels, so a seed that trains badly counts against both). Both
give a 95% interval of the difference from Student's t, whose distribution function is
computed here from the regularized incomplete beta function (no SciPy dependency).
"""

from __future__ import annotations

import math
from typing import Sequence


def _beta_fraction(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function, by the modified Lentz method."""
    tiny, c, d = 1e-300, 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    frac = d
    for m in range(1, 500):
        for num in (m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
                    -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            frac *= c * d
        if abs(c * d - 1.0) < 1e-15:
            break
    return frac


def betainc(a: float, b: float, x: float) -> float:
    """The regularized incomplete beta function I_x(a, b), for a, b > 0 and 0 <= x <= 1."""
    if not (a > 0 and b > 0 and 0.0 <= x <= 1.0):
        raise ValueError(f"betainc needs a > 0, b > 0 and 0 <= x <= 1; got a={a}, b={b}, x={x}.")
    if x in (0.0, 1.0):
        return x
    log_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x < (a + 1.0) / (a + b + 2.0):  # the fraction converges fast on this side; else use symmetry
        return math.exp(log_front) * _beta_fraction(a, b, x) / a
    return 1.0 - math.exp(log_front) * _beta_fraction(b, a, 1.0 - x) / b


def t_cdf(t: float, df: float) -> float:
    """P(T <= t) for Student's t with ``df`` > 0 degrees of freedom (fractional allowed)."""
    if not df > 0:
        raise ValueError(f"Student's t needs more than 0 degrees of freedom; got {df}.")
    tail = 0.5 * betainc(df / 2.0, 0.5, df / (df + t * t))
    return 1.0 - tail if t > 0 else tail


def t_quantile(p: float, df: float) -> float:
    """The t with P(T <= t) = p (0 < p < 1), by bisection on ``t_cdf``."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"a quantile needs 0 < p < 1; got {p}.")
    if p < 0.5:
        return -t_quantile(1.0 - p, df)
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if t_cdf(mid, df) < p else (lo, mid)
        if hi - lo < 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


# A variance this small (relative to the squared means) is rounding, not spread: 0.3 - 0.1 and
# 0.4 - 0.2 differ in the last bit, and a t of 1e16 from them would be noise.
_NO_SPREAD = 1e-24


def _mean_var(x: Sequence[float]) -> tuple[float, float]:
    m = sum(x) / len(x)
    return m, sum((v - m) ** 2 for v in x) / (len(x) - 1)


def _interval(diff: float, se: float, df: float, level: float) -> tuple[float, float]:
    half = t_quantile(0.5 + level / 2.0, df) * se
    return diff - half, diff + half


def welch(a: Sequence[float], b: Sequence[float], level: float = 0.95) -> dict | None:
    """Welch's unequal-variance t of mean(a) - mean(b), its Welch-Satterthwaite degrees of
    freedom and ``level`` interval; None unless each side has two samples and some spread."""
    if len(a) < 2 or len(b) < 2:
        return None
    (ma, va), (mb, vb) = _mean_var(a), _mean_var(b)
    ea, eb = va / len(a), vb / len(b)
    if ea + eb <= _NO_SPREAD * max(1.0, ma * ma, mb * mb):
        return None
    se = math.sqrt(ea + eb)
    df = (ea + eb) ** 2 / (ea ** 2 / (len(a) - 1) + eb ** 2 / (len(b) - 1))
    diff = ma - mb
    return {"difference": diff, "t": diff / se, "df": df, "interval": _interval(diff, se, df, level)}


def paired(a: Sequence[float], b: Sequence[float], level: float = 0.95) -> dict | None:
    """The paired t of the mean of a[i] - b[i] (n - 1 degrees of freedom) and its ``level``
    interval; None unless there are two pairs and the differences vary."""
    if len(a) != len(b):
        raise ValueError(f"paired samples need the same length; got {len(a)} and {len(b)}.")
    if len(a) < 2:
        return None
    m, v = _mean_var([x - y for x, y in zip(a, b)])
    if v <= _NO_SPREAD * max(1.0, m * m):
        return None
    se, df = math.sqrt(v / len(a)), len(a) - 1
    return {"difference": m, "t": m / se, "df": df, "n": len(a), "interval": _interval(m, se, df, level)}


def compare_seeds(runs: dict[str, list[tuple[int | None, float]]], reference: str,
                  level: float = 0.95) -> list[dict]:
    """Each recipe against ``reference``, its runs given as {recipe: [(training seed, success)]}.

    Returns, per recipe in the given order: its runs' count, mean and standard deviation
    (None with one run), and, for the others, the difference of means, Welch's comparison of all runs and the paired
    one over the seeds that each of the two has exactly once (``welch`` / ``paired``: None where
    undefined); differences are recipe minus reference, positive where the recipe does better."""
    if reference not in runs:
        raise ValueError(f"the reference {reference!r} has no runs; recipes with runs: {', '.join(runs)}.")

    def by_seed(rs: list[tuple[int | None, float]]) -> dict[int, float]:
        seeds = [s for s, _ in rs]
        return {s: r for s, r in rs if s is not None and seeds.count(s) == 1}

    ref_rates, ref_seeds = [r for _, r in runs[reference]], by_seed(runs[reference])
    ref_mean = sum(ref_rates) / len(ref_rates)
    out = []
    for name, rs in runs.items():
        rates = [r for _, r in rs]
        row = {"name": name, "runs": len(rates), "mean": sum(rates) / len(rates),
               "sd": math.sqrt(_mean_var(rates)[1]) if len(rates) > 1 else None}
        if name != reference:
            mine = by_seed(rs)
            common = [s for s in mine if s in ref_seeds]
            row["difference"] = row["mean"] - ref_mean
            row["welch"] = welch(rates, ref_rates, level)
            row["paired"] = paired([mine[s] for s in common], [ref_seeds[s] for s in common], level)
        out.append(row)
    return out
