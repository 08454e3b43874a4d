"""Statistics across training seeds (eval/seeds.py) and the ablation's across-seeds table."""

import math

import pytest

from eval.seeds import betainc, compare_seeds, paired, t_cdf, t_quantile, welch
from eval.table import seed_comparison, signed, to_markdown


def test_incomplete_beta_and_student_t_match_closed_forms_and_tables():
    # I_x(2, 3) = sum_{j=2..4} C(4, j) x^j (1 - x)^(4 - j); at x = 0.4: 0.3456 + 0.1536 + 0.0256
    assert betainc(2, 3, 0.4) == pytest.approx(0.5248, abs=1e-12)
    assert betainc(0.5, 0.5, 0.5) == pytest.approx(0.5, abs=1e-12) and betainc(3, 4, 1.0) == 1.0
    for t in (-30.0, -2.0, 0.3, 1.0, 7.5):  # one degree of freedom is Cauchy: 1/2 + atan(t) / pi
        assert t_cdf(t, 1) == pytest.approx(0.5 + math.atan(t) / math.pi, abs=1e-12)
    # two degrees of freedom: 1/2 + t / (2 sqrt(2 + t^2))
    assert t_cdf(1.5, 2) == pytest.approx(0.5 + 1.5 / (2 * math.sqrt(2 + 1.5 ** 2)), abs=1e-12)
    # the printed tables' two-sided 95% critical values, and the normal's as df grows
    for df, q in ((1, 12.7062), (2, 4.3027), (3, 3.1824), (10, 2.2281), (30, 2.0423), (1e7, 1.9600)):
        assert t_quantile(0.975, df) == pytest.approx(q, abs=1e-4)
    assert t_quantile(0.025, 2.5) == pytest.approx(-t_quantile(0.975, 2.5), abs=1e-9)
    assert t_cdf(t_quantile(0.9, 2.7), 2.7) == pytest.approx(0.9, abs=1e-10)
    with pytest.raises(ValueError, match="0 < p < 1"):
        t_quantile(1.0, 3)
    with pytest.raises(ValueError, match="more than 0 degrees of freedom"):
        t_cdf(1.0, 0)


def test_welch_and_paired_t_by_hand():
    # means 2 and 4, variances 1 and 4: se = sqrt(1/3 + 4/3), df = (5/3)^2 / ((1/3)^2 / 2 + (4/3)^2 / 2) = 50/17
    w = welch([1, 2, 3], [2, 4, 6])
    assert w["difference"] == -2 and w["t"] == pytest.approx(-2 / math.sqrt(5 / 3))
    assert w["df"] == pytest.approx(50 / 17)
    half = t_quantile(0.975, 50 / 17) * math.sqrt(5 / 3)
    assert w["interval"] == pytest.approx((-2 - half, -2 + half))
    # differences 1, 2, 3: mean 2, sd 1, t = 2 / (1 / sqrt 3), two degrees of freedom, 4.3027 / sqrt 3 each side
    p = paired([2, 4, 6], [1, 2, 3])
    assert (p["difference"], p["df"], p["n"]) == (2, 2, 3) and p["t"] == pytest.approx(2 * math.sqrt(3))
    assert p["interval"] == pytest.approx((2 - 4.3027 / math.sqrt(3), 2 + 4.3027 / math.sqrt(3)), abs=1e-4)
    assert welch([0.5], [0.1, 0.2]) is None and welch([0.5, 0.5], [0.1, 0.1]) is None
    assert paired([0.3], [0.1]) is None and paired([0.3, 0.4], [0.1, 0.2]) is None  # one pair; no spread
    with pytest.raises(ValueError, match="the same length"):
        paired([0.1, 0.2], [0.1])


def test_compare_seeds_pairs_only_seeds_both_have_once():
    runs = {"attention": [(1, 0.6), (2, 0.7), (3, 0.8)],
            "none": [(1, 0.5), (2, 0.7), (4, 0.4), (4, 0.6)]}  # seed 4 twice: unpaired; seed 3 missing
    att, none = compare_seeds(runs, "attention")
    assert (att["runs"], att["mean"], att["sd"]) == (3, pytest.approx(0.7), pytest.approx(0.1))
    assert "welch" not in att and none["runs"] == 4 and none["mean"] == pytest.approx(0.55)
    assert none["welch"]["df"] > 0 and none["welch"]["difference"] == pytest.approx(0.55 - 0.7)
    assert none["difference"] == pytest.approx(0.55 - 0.7) and "difference" not in att
    # paired over seeds 1 and 2: differences -0.1 and 0.0, mean -0.05, sd 0.0707, t = -1 with one degree of freedom
    assert none["paired"]["n"] == 2 and none["paired"]["t"] == pytest.approx(-1.0)
    assert compare_seeds({"a": [(None, 0.5)], "b": [(1, 0.4)]}, "a")[1]["paired"] is None
    with pytest.raises(ValueError, match="the reference 'max' has no runs; recipes with runs: a, b"):
        compare_seeds({"a": [(1, 0.5)], "b": [(1, 0.4)]}, "max")


def _row(pooling, ants, seed, done):
    return {"key": f"{pooling}-{seed}-{ants}", "label": pooling, "pooling": pooling, "ants": ants,
            "checkpoint": f"{pooling}-{seed}/latest.pt", "checkpoint_sha256": f"{pooling}{seed}", "env_steps": 8,
            "train_seed": seed, "reused": False,
            "ours": {"success_rate": done / 10, "completed": done, "episodes": 10, "avg_time_left": 0.5}}


def test_ablation_markdown_compares_seeds_against_attention():
    rows = [_row(p, a, s, d) for p, s, d5, d8 in (("attention", 1, 6, 7), ("attention", 2, 8, 8),
                                                  ("none", 1, 5, 6), ("none", 2, 5, 8))
            for a, d in ((5, d5), (8, d8))]
    table = {"kind": "pooling", "episodes": 10, "seed": 5, "rows": rows}
    comparison = seed_comparison(table)
    att, none = comparison[5]
    assert att["mean"] == pytest.approx(0.7) and none["mean"] == pytest.approx(0.5)
    # differences by seed at 5 ants: -0.1 and -0.3: mean -0.2, sd 0.1414, t = -0.2 / 0.1 = -2, one degree of freedom
    assert none["paired"]["t"] == pytest.approx(-2.0) and none["paired"]["n"] == 2
    # Welch: variances 0.02 and 0: se = 0.1, df = 0.01^2 / (0.01^2 / 1) = 1
    assert none["welch"]["t"] == pytest.approx(-2.0) and none["welch"]["df"] == pytest.approx(1.0)
    lo, hi = -0.2 - 12.7062 * 0.1, -0.2 + 12.7062 * 0.1
    md = to_markdown(table)
    assert "| attention (HIVE) | 5 | 2 | 0.700 ± 0.141 | | | | | |" in md
    assert f"| none (no communication) | 5 | 2 | 0.500 ± 0.000 | -0.200 | -2.00 (1.0) | {lo:+.3f} to {hi:+.3f} " \
           f"| -2.00 (2) | {lo:+.3f} to {hi:+.3f} |" in md
    # at 8 ants the differences by seed are -0.1 and 0.0 (t = -1); none's runs 0.6 and 0.8
    assert comparison[8][1]["paired"]["t"] == pytest.approx(-1.0)
    one_run = {**table, "rows": [r for r in rows if r["train_seed"] == 1]}
    assert seed_comparison(one_run) == {} and "Across seeds" not in to_markdown(one_run)


def test_signed_numbers_that_round_to_zero_carry_no_sign():
    assert [signed(x) for x in (-0.0003, 0.0004, 0.0, -0.0006, 0.25)] == ["0.000", "0.000", "0.000", "-0.001", "+0.250"]
    assert signed(-0.004, 2) == "0.00" and signed(-0.006, 2) == "-0.01"
