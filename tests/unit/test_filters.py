"""quad_model.filters: the Butterworth design and stepping that the moment estimator, INDI and the
batch simulator's estimator lag share, checked against scipy.signal."""
import numpy as np
import pytest
from scipy import signal

from quad_model.filters import ButterworthLowPass, butter_lowpass_sos, sos_steady_state


@pytest.mark.parametrize("order", range(1, 9))
def test_design_equals_scipy_butter(order):
    # low cutoffs, the graph's ones, and cutoffs above a quarter of the rate (where scipy pairs
    # the odd order's zero with another section)
    for cutoff, rate in ((8.0, 500.0), (30.0, 500.0), (0.5, 100.0), (24.0, 100.0), (35.0, 100.0), (45.0, 100.0)):
        ref = signal.butter(order, cutoff, fs=rate, output="sos")
        sos = butter_lowpass_sos(order, cutoff, rate)
        assert sos.shape == ref.shape
        np.testing.assert_allclose(sos, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
        zi = signal.sosfilt_zi(ref)
        np.testing.assert_allclose(sos_steady_state(sos), zi, rtol=0, atol=1e-9 * np.abs(zi).max())


def test_stepping_equals_sosfilt_and_is_causal():
    x = np.random.default_rng(0).standard_normal((400, 3)) + 3.0
    lp = ButterworthLowPass(3, 8.0, 500.0, 2)
    y = np.array([lp.step(row) for row in x])
    ref, _ = signal.sosfilt(lp.sos, x, axis=0, zi=signal.sosfilt_zi(lp.sos)[:, :, None] * x[0][None, None, :])
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-12)
    # an impulse at sample 100 gives nothing before it, then the response
    lp = ButterworthLowPass(1, 8.0, 500.0, 3)
    imp = np.zeros((300, 1))
    imp[100] = 1.0
    out = np.array([lp.step(v) for v in imp])[:, 0]
    assert np.all(out[:100] == 0.0) and out[100] > 0.0
    # unit DC gain; a constant start passes without transient; reset starts again
    lp.reset()
    assert not lp.started
    assert np.allclose([lp.step(np.array([2.5]))[0] for _ in range(5)], 2.5, atol=1e-12)


def test_bad_designs_and_samples_are_refused():
    with pytest.raises(ValueError, match="must lie in"):
        ButterworthLowPass(3, 300.0, 500.0)
    with pytest.raises(ValueError, match="order"):
        butter_lowpass_sos(0, 8.0, 500.0)
    with pytest.raises(ValueError, match="sample rate"):
        ButterworthLowPass(3, 8.0, 0.0)
    with pytest.raises(ValueError, match="expects shape"):
        ButterworthLowPass(3, 8.0, 500.0).step(np.zeros(4))
