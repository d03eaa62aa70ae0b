"""The docs' comparative claims (tools/docs/stats.py, the `comparatives`, `compare-headline`
and `fig1-verdict` blocks): rliable's statistics against scipy, and a claim written only
where its interval allows it."""

import json

import numpy as np
import pytest
from scipy import stats as scipy_stats

from tools.docs import blocks, stats


@pytest.mark.parametrize("n", [4, 7, 10, 13])
def test_iqm_is_scipys_trimmed_mean(n):
    x = np.random.default_rng(n).normal(size=n)
    assert stats.iqm(x) == pytest.approx(scipy_stats.trim_mean(x, 0.25))


def test_probability_of_improvement_is_mann_whitneys_u_over_the_pairs():
    rng = np.random.default_rng(1)
    x, y = rng.integers(0, 4, size=10).astype(float), rng.integers(0, 4, size=7).astype(float)
    u = scipy_stats.mannwhitneyu(x, y).statistic  # ties count half
    assert stats.prob_improvement(x, y) == pytest.approx(u / (10 * 7))
    assert stats.prob_improvement(x, x) == pytest.approx(0.5)


def test_the_bootstrap_is_seeded_and_brackets_its_point():
    x, y = np.linspace(0, 1, 10), np.linspace(0.3, 1.3, 10)
    a = stats.bootstrap_ci([x, y], stats.prob_improvement)
    assert a == stats.bootstrap_ci([x, y], stats.prob_improvement)
    assert a[1] <= a[0] <= a[2]
    assert stats.bootstrap_ci([np.full(10, 2.0)], stats.iqm) == (2.0, 2.0, 2.0)
    wide = stats.bootstrap_ci([np.r_[x, 5 * x]], stats.iqm)
    assert wide[2] - wide[1] > a[2] - a[1] or wide[2] - wide[1] > 0


def _data(tmp_path, learners: dict[str, np.ndarray], steps: int = 5000) -> dict:
    """A committed comparison of `learners` (trials x curve points, every 100 steps)."""
    (tmp_path / "renders").mkdir()
    np.savez(tmp_path / "renders" / "compare_kinematic.npz", **learners)
    reach = {k: {"per_trial": [1000] * len(v), "median": 1000.0} for k, v in learners.items()}
    compare = {
        "steps": steps, "curve_every": 100, "window": 1000,
        "learners": {k: {"final_per_trial": list(v[:, -1]), "steps_to_90pct": reach[k]}
                     for k, v in learners.items()},
    }  # fmt: skip
    return {"root": tmp_path, "compare": {"kinematic": json.loads(json.dumps(compare))}}


def test_a_learner_is_bold_only_where_it_is_ahead_of_every_other(tmp_path):
    rng = np.random.default_rng(0)
    curve = lambda m: np.full((10, 50), m) + rng.normal(0, 0.01, (10, 50))  # noqa: E731
    d = _data(tmp_path, {"fast": curve(1.0), "slow": curve(0.5), "twin": curve(0.5)})
    text = blocks.block_comparatives(d, "kinematic")
    row = {line.split(" | ")[0][2:]: line for line in text.splitlines() if line.startswith("| ")}
    assert row["fast"].count("**") == 2 * 3  # at 1k, 2k, 5k; not the steps (all tied)
    assert "**" not in row["slow"] + row["twin"]
    assert "* at 5k: fast has the highest IQM" in text and "ahead of every other" in text
    assert "* steps to 90 %:" in text and "not separated from the next" in text


def test_two_alike_learners_are_said_to_be_not_separated(tmp_path):
    rng = np.random.default_rng(2)
    d = _data(tmp_path, {k: 1.0 + rng.normal(0, 0.1, (10, 50)) for k in ("a", "b")})
    text = blocks.block_comparatives(d, "kinematic")
    assert "**" not in text.split("\n\n")[0]
    assert text.count("not separated from the next (its interval contains 0.5)") == 4


def test_the_fig1_verdict_says_smaller_spread_only_when_its_interval_is_below_one():
    def fig1(nac, sga):
        return {"kinematic_lam0.9": {"final_velocity": {"nac": {"per_trial": nac}}},
                "kinematic": {"final_velocity": {"sga": {"per_trial": sga}}}}  # fmt: skip

    tight, loose = list(1.6 + 0.01 * np.arange(10)), list(1.0 + 0.05 * np.arange(10))
    text = blocks.block_fig1_verdict({"fig1": fig1(tight, loose)})
    assert "faster than SGA" in text and "a smaller spread" in text
    text = blocks.block_fig1_verdict({"fig1": fig1(loose, loose)})
    assert "not separated from SGA" in text and "a spread not separated from SGA's" in text
