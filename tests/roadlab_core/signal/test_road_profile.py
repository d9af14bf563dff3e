"""ISO 8608 road profiles: spectrum level, variance, reproducibility, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import welch

from roadlab_core.signal.road_profile import iso8608_profile, iso8608_psd, iso8608_variance_m2


def test_shape_spacing_and_zero_mean() -> None:
    d, z = iso8608_profile("C", 100.0, 0.05, seed=1)
    assert d.shape == z.shape == (2000,)
    np.testing.assert_allclose(np.diff(d), 0.05)
    assert abs(z.mean()) < 1e-12


def test_variance_matches_closed_form() -> None:
    # long road: the discrete band sum converges to the integral of the PSD
    _, z = iso8608_profile("C", 5000.0, 0.05, seed=3)
    expected = iso8608_variance_m2("C", 0.011, 2.83)
    assert z.var() == pytest.approx(expected, rel=0.02)
    assert np.sqrt(expected) == pytest.approx(0.0152, rel=0.01)  # about 15 mm for class C


def test_welch_psd_follows_class_level() -> None:
    _, z = iso8608_profile("B", 4000.0, 0.05, seed=7)
    n, g = welch(z, fs=1 / 0.05, nperseg=4096)
    sel = (n > 0.1) & (n < 2.0)
    ratio = g[sel] / iso8608_psd("B", n[sel])
    assert np.median(ratio) == pytest.approx(1.0, rel=0.15)


def test_classes_scale_by_four_in_variance() -> None:
    _, zb = iso8608_profile("B", 1000.0, 0.1, seed=5)
    _, zd = iso8608_profile("D", 1000.0, 0.1, seed=5)
    np.testing.assert_allclose(zd, 4.0 * zb, rtol=1e-12)  # same phases, PSD x16 -> amplitude x4


def test_seed_reproducible_and_different() -> None:
    a = iso8608_profile("C", 200.0, 0.1, seed=11)[1]
    b = iso8608_profile("C", 200.0, 0.1, seed=11)[1]
    c = iso8608_profile("C", 200.0, 0.1, seed=12)[1]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_band_outside_nyquist_is_clipped() -> None:
    _, z = iso8608_profile("C", 2000.0, 0.25, seed=2)  # Nyquist 2 cycles/m < 2.83
    assert z.var() == pytest.approx(iso8608_variance_m2("C", 0.011, 2.0), rel=0.03)


@pytest.mark.parametrize(
    ("cls", "length", "dx"),
    [("Z", 100.0, 0.1), ("C", -1.0, 0.1), ("C", 100.0, 0.0), ("C", 100.0, 80.0), ("C", 10.0, np.nan)],
)
def test_bad_input_raises(cls: str, length: float, dx: float) -> None:
    with pytest.raises(ValueError):
        iso8608_profile(cls, length, dx, seed=0)
