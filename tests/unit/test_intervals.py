"""Wilson score intervals and Newcombe's difference interval against the published tables:
Newcombe (1998), Statistics in Medicine 17:857-872, Table I (method 3, the Wilson score interval)
and Table II (method 10, the hybrid score interval of a difference), to their 4 decimals."""
import pytest

from flight_analysis.intervals import difference, wilson, z_value


@pytest.mark.parametrize("k, n, lo, hi", [(81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605),
                                          (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718),
                                          (15, 20, 0.5313, 0.8881)])
def test_wilson_matches_newcombe_table_1(k, n, lo, hi):
    assert wilson(k, n) == pytest.approx((lo, hi), abs=5e-5)


@pytest.mark.parametrize("a, lo, hi", [((56, 70, 48, 80), 0.0524, 0.3339), ((9, 10, 3, 10), 0.1705, 0.8090),
                                       ((5, 56, 0, 29), -0.0381, 0.1926), ((0, 10, 0, 20), -0.1611, 0.2775),
                                       ((0, 10, 0, 10), -0.2775, 0.2775), ((10, 10, 0, 20), 0.6791, 1.0),
                                       ((10, 10, 0, 10), 0.6075, 1.0)])
def test_difference_matches_newcombe_table_2(a, lo, hi):
    d, l, u = difference(*a)
    assert d == pytest.approx(a[0] / a[1] - a[2] / a[3]) and (l, u) == pytest.approx((lo, hi), abs=5e-5)


def test_the_ends_and_bad_input():
    assert wilson(200, 200)[1] == 1.0 and wilson(200, 200)[0] == pytest.approx(0.98115, abs=1e-5)
    assert z_value(0.95) == pytest.approx(1.959964, abs=1e-6)
    with pytest.raises(ValueError, match="need 0 <= k <= n and n >= 1, got k=3, n=2"):
        wilson(3, 2)
    with pytest.raises(ValueError, match="confidence must be in"):
        wilson(1, 2, 1.5)
