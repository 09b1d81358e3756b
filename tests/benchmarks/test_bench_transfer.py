"""benchmarks/bench_transfer.py's one-sided Fisher exact test (its tables' p column)."""

from __future__ import annotations

import pytest
from scipy.stats import fisher_exact

from benchmarks.bench_transfer import fisher_greater


@pytest.mark.parametrize(
    ("a", "n", "b", "m"),
    [(20, 20, 6, 20), (2, 10, 2, 10), (6, 50, 0, 50), (0, 20, 5, 20), (3, 7, 1, 9)],
)
def test_fisher_greater_is_the_one_sided_exact_test(a, n, b, m):
    # p that a successes in n beat b in m by luck: scipy's "greater" on the 2x2 table
    _, expected = fisher_exact([[a, n - a], [b, m - b]], alternative="greater")
    assert fisher_greater(a, n, b, m) == pytest.approx(expected)


def test_fisher_greater_figures_quoted_in_the_docs():
    assert fisher_greater(20, 20, 6, 20) == pytest.approx(1.67e-6, rel=1e-2)
    assert fisher_greater(2, 10, 2, 10) == pytest.approx(0.709, abs=1e-3)
    assert fisher_greater(19, 20, 20, 20) == 1.0
