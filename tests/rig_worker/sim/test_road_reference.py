"""Road and harmonic references for simulation studies: limits respected, rear = front delayed."""

from __future__ import annotations

import numpy as np

from rig_worker.sim.road_reference import harmonic_reference, road_reference
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.harmonic import HarmonicSeries


def test_road_reference_respects_the_envelope_and_delays_the_rear() -> None:
    env = RigEnvelope()
    speed = env.wheelbase_m / 0.125  # rear delay of exactly 125 ticks
    ref, usage = road_reference("C", speed, 6.0, seed=4, target_peak_m=0.02)
    assert ref.x_m.shape == (ref.t_s.size, 2)
    assert np.max(np.abs(ref.v_m_s)) <= env.max_velocity_m_s * 1.001
    assert np.max(np.abs(ref.x_m - env.mid_stroke_m)) <= 0.02 + 1e-9
    delay = 125
    # away from the fades the rear is the front delayed by wheelbase / speed (each has its own mean offset)
    mid = slice(1500, ref.t_s.size - 1500)
    diff = ref.x_m[mid, 1] - ref.x_m[mid.start - delay : mid.stop - delay, 0]
    assert np.ptp(diff) < 2e-6
    assert usage.scale_limited_by in ("target_peak", "velocity", "acceleration")


def test_harmonic_reference_scales_to_the_target_peak() -> None:
    series = HarmonicSeries(np.array([2.0, 5.0]), np.array([1.0, 0.5]), np.array([0.3, -0.2]))
    ref, usage = harmonic_reference(series, 5.0, 0.1, target_peak_m=0.005)
    assert usage.scale_limited_by == "target_peak"
    assert np.max(np.abs(ref.x_m - RigEnvelope().mid_stroke_m)) <= 0.005 + 1e-9
    np.testing.assert_allclose(np.gradient(ref.x_m[:, 0], 1e-3)[5:-5], ref.v_m_s[5:-5, 0], rtol=0, atol=2e-4)
