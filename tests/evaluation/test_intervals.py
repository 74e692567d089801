import math

import pytest
from scipy.stats import binomtest

from declutter.evaluation.intervals import completion_interval, sign_test_p, wilson_interval


@pytest.mark.parametrize("k,n", [(94, 100), (52, 100), (0, 10), (10, 10), (1, 3)])
def test_wilson_interval_equals_scipys(k, n):
    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    low, high = wilson_interval(k, n)
    assert low == pytest.approx(ref.low, abs=1e-9)
    assert high == pytest.approx(ref.high, abs=1e-9)
    assert low <= k / n <= high


def test_completion_interval_reads_a_summary():
    assert completion_interval({"completion_rate": 0.94, "episodes": 100}) == wilson_interval(94, 100)
    assert all(math.isnan(v) for v in completion_interval({"completion_rate": math.nan, "episodes": 0}))


@pytest.mark.parametrize("gained,lost", [(28, 14), (3, 1), (0, 5), (7, 7), (13, 15)])
def test_sign_test_equals_scipys_binomial_test(gained, lost):
    assert sign_test_p(gained, lost) == pytest.approx(binomtest(gained, gained + lost).pvalue, rel=1e-9)


def test_sign_test_of_no_disagreement_is_one_and_bad_counts_are_refused():
    assert sign_test_p(0, 0) == 1.0
    with pytest.raises(ValueError, match="counts"):
        sign_test_p(-1, 2)
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(5, 3)
