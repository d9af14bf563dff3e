"""Fast source evaluation (all four orders at once, compiled grid recurrence) against the models' own methods."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.signal.harmonic import HarmonicSeries
from roadlab_core.signal.reference import ShapingOptions, delayed_pair, shape_reference
from roadlab_core.signal.sampled_displacement import SampledDisplacement
from roadlab_core.signal.segmented import SegmentedHarmonicModel, segment_bounds
from roadlab_core.signal.source_eval import grid_derivatives, source_derivatives

RNG = np.random.default_rng(7)


def random_series(k: int, t0: float = 0.0) -> HarmonicSeries:
    return HarmonicSeries(RNG.uniform(0.5, 25.0, k), RNG.normal(size=k), RNG.normal(size=k), t0_s=t0)


def segmented_model() -> SegmentedHarmonicModel:
    b = segment_bounds(0.0, 40.0, 10.0, 2.0)
    return SegmentedHarmonicModel(tuple(random_series(12, float(s)) for s, _ in b), b[:, 0], b[:, 1], 2.0)


def own_orders(source, t):
    return np.stack([source.displacement(t, n) for n in range(4)])


@pytest.mark.parametrize("make", [lambda: random_series(40, t0=3.0), segmented_model])
def test_all_orders_match_the_models_own_derivatives(make):
    source = make()
    t = np.sort(RNG.uniform(-2.0, 45.0, 3000))
    expected = own_orders(source, t)
    got = source_derivatives(source, t)
    for n in range(4):
        np.testing.assert_allclose(got[n], expected[n], rtol=1e-9, atol=1e-12 * np.abs(expected[n]).max())


@pytest.mark.parametrize("make", [lambda: random_series(40, t0=3.0), segmented_model])
def test_grid_recurrence_matches_and_is_chunk_invariant(make):
    source = make()
    offset, dt, k0, n = -0.37, 1e-3, 5, 41_000  # spans several anchor blocks and all segments
    t = offset + np.arange(k0, k0 + n) * dt
    expected = own_orders(source, t)
    grid = grid_derivatives(source, offset, dt, k0, n)
    for order in range(4):
        scale = np.abs(expected[order]).max()
        np.testing.assert_allclose(grid[order], expected[order], rtol=0, atol=1e-11 * scale)
    # any split into chunks gives bit-identical values
    parts = [
        grid_derivatives(source, offset, dt, a, b - a) for a, b in ((5, 1000), (1000, 1003), (1003, k0 + n))
    ]
    np.testing.assert_array_equal(np.concatenate(parts, axis=1), grid)


def test_generic_sources_use_their_own_method():
    t = np.linspace(0, 5, 2001)
    sd = SampledDisplacement(t, 0.01 * np.sin(2 * np.pi * t))
    got = grid_derivatives(sd, 1.0, 0.01, 0, 300)
    np.testing.assert_array_equal(got[2], sd.displacement(1.0 + np.arange(300) * 0.01, 2))


def test_long_segmented_reference_is_sampled_consistently():
    model = segmented_model()
    ref = shape_reference(
        *delayed_pair(model, 0.1, model.span_s),
        options=ShapingOptions(scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True),
    )
    s = ref.sample(1000.0)
    tau = s.t_s[::997]
    np.testing.assert_allclose(ref.evaluate(tau)[0], s.x_m[::997], atol=1e-12)
    np.testing.assert_allclose(ref.evaluate(tau)[3], s.j_m_s3[::997], rtol=1e-9, atol=1e-9)
