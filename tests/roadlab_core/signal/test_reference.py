"""Rig-safe reference shaping: envelope defaults, fades, delay, limits (property-based), refusals, sampling."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roadlab_core.errors import InvalidInput
from roadlab_core.signal.envelope import Hydraulics, RigEnvelope
from roadlab_core.signal.harmonic import HarmonicSeries
from roadlab_core.signal.reference import (
    ActuatorSource,
    ReferenceSamples,
    ShapedReference,
    ShapingOptions,
    channel_pair,
    delayed_pair,
    fade_envelope,
    product_rule,
    shape_reference,
    smooth_ramp,
    source_derivatives,
)

ALL_SCALING = ShapingOptions(scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True)


def series(freqs, amps_m, phases=None, t0_s=0.0) -> HarmonicSeries:
    """A series whose *displacement* has amplitude amps_m at freqs (acceleration = -w^2 x)."""
    f = np.asarray(freqs, float)
    x_amp = np.asarray(amps_m, float)
    ph = np.zeros_like(f) if phases is None else np.asarray(phases, float)
    w = 2 * np.pi * f
    # x = X cos(w t + ph) -> a = -w^2 X (cos ph cos - sin ph sin)
    return HarmonicSeries(f, -(w**2) * x_amp * np.cos(ph), (w**2) * x_amp * np.sin(ph), t0_s)


# ---- envelope ------------------------------------------------------------------------------------


def test_envelope_defaults_follow_from_the_hydraulics():
    env = RigEnvelope()
    assert env.stroke_m == 0.125 and env.mid_stroke_m == 0.0625 and env.wheelbase_m == 1.145
    # independent arithmetic: K_v = 60 l/min / sqrt(35 bar); per direction and wheel load W
    # (A_A^3 + A_B^3) v^2 / K_v^2 + b v = A_A p_s - A_B p_t - W - F_c (extending)
    #                                    = A_B p_s - A_A p_t + W - F_c (retracting)
    # (the default cylinder is the paper's single-rod 80/56 mm: cap A_A, annulus A_B)
    aa, ab = math.pi / 4 * 0.08**2, math.pi / 4 * (0.08**2 - 0.056**2)
    kv = 1e-3 / math.sqrt(35e5)
    pt = Hydraulics().tank_pressure_pa
    qa, b = (aa**3 + ab**3) / kv**2, 2000.0
    speeds = []
    for w in ((4 + 10 + 0.47 * 104) * 9.81, (4 + 10 + 0.53 * 104) * 9.81):
        for c in (aa * 210e5 - ab * pt - w - 300.0, ab * 210e5 - aa * pt + w - 300.0):
            speeds.append((-b + math.sqrt(b * b + 4 * qa * c)) / (2 * qa))
    assert env.max_velocity_m_s == pytest.approx(0.75 * min(speeds), rel=1e-12)
    assert 0.2 < env.max_velocity_m_s < 0.3  # retracting (0.32 m/s open) is the slower direction
    force = math.pi / 4 * (0.08**2 - 0.056**2) * 140e5
    assert env.max_acceleration_m_s2 == pytest.approx(0.5 * force / (4 + 10 + 0.53 * 104), rel=1e-12)
    assert env.rear_delay_s(11.45) == pytest.approx(0.1, rel=1e-12)


@pytest.mark.parametrize(
    ("overrides", "needle"),
    [
        ({"stroke_m": -0.1}, "stroke_m must be > 0"),
        ({"margin_m": 0.07}, "margin_m"),
        ({"mid_stroke_m": 0.002}, "mid_stroke_m"),
        ({"max_velocity_m_s": 0.0}, "max_velocity_m_s must be > 0"),
        ({"max_acceleration_m_s2": float("nan")}, "finite"),
        ({"bogus": 1.0}, "unknown field"),
    ],
)
def test_envelope_rejects_bad_values(overrides, needle):
    with pytest.raises(InvalidInput, match=needle):
        RigEnvelope().with_overrides(**overrides)


def test_envelope_new_stroke_moves_mid_and_round_trips():
    env = RigEnvelope().with_overrides(stroke_m=0.2, margin_m=0.01)
    assert env.mid_stroke_m == 0.1
    assert RigEnvelope.from_dict(env.to_dict()) == env
    with pytest.raises(InvalidInput, match="speed"):
        env.rear_delay_s(0.0)


# ---- ramps, product rule --------------------------------------------------------------------------


def test_smooth_ramp_is_c3_and_matches_the_runtime_fade():
    from rig_worker.safety.runtime import _fade_gain

    s = np.linspace(-0.2, 1.2, 141)
    r = smooth_ramp(s)
    runtime = np.array([_fade_gain(float(v)) for v in s]).T  # 1 - S and its derivatives
    np.testing.assert_allclose(r[0], 1.0 - runtime[0], atol=1e-14)
    np.testing.assert_allclose(r[1:], -runtime[1:], atol=1e-11)
    for end in (0.0, 1.0):
        np.testing.assert_allclose(smooth_ramp([end])[1:, 0], 0.0, atol=1e-12)
    # derivatives against central differences
    h = 1e-5
    s = np.linspace(0.05, 0.95, 19)
    for n in range(3):
        fd = (smooth_ramp(s + h)[n] - smooth_ramp(s - h)[n]) / (2 * h)
        np.testing.assert_allclose(smooth_ramp(s)[n + 1], fd, rtol=1e-6, atol=1e-6)


def test_product_rule_against_an_analytic_product():
    t = np.linspace(0, 2, 50)
    w, lam = 3.0, 0.7
    f = np.stack([np.sin(w * t), w * np.cos(w * t), -(w**2) * np.sin(w * t), -(w**3) * np.cos(w * t)])
    g = np.stack([lam**n * np.exp(lam * t) for n in range(4)])
    # third derivative of sin(wt) e^(lam t), by hand
    e = np.exp(lam * t)
    d3 = e * ((lam**3 - 3 * lam * w**2) * np.sin(w * t) + (3 * lam**2 * w - w**3) * np.cos(w * t))
    np.testing.assert_allclose(product_rule(f, g)[3], d3, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(product_rule(f, g)[0], np.sin(w * t) * e, rtol=1e-14)


def test_fade_envelope_shape():
    tau = np.array([-0.5, 0.0, 0.5, 1.0, 3.0, 5.0, 5.5, 6.0, 6.5])
    g = fade_envelope(tau, duration_s=6.0, fade_s=1.0)
    np.testing.assert_allclose(g[0], [0, 0, 0.5, 1, 1, 1, 0.5, 0, 0], atol=1e-14)
    np.testing.assert_allclose(g[1:, [0, 1, 3, 4, 5, 7, 8]], 0.0, atol=1e-12)


def test_harmonic_fast_path_equals_the_series_own_derivatives():
    hs = HarmonicSeries(
        np.array([1.3, 7.7, 22.0]), np.array([2.0, -1.0, 0.5]), np.array([0.3, 0.8, -2.0]), t0_s=0.4
    )
    t = np.linspace(-1, 3, 333)
    fast = source_derivatives(hs, t)
    for n in range(4):
        np.testing.assert_allclose(fast[n], hs.displacement(t, n), rtol=1e-10, atol=1e-12)


# ---- construction: window, fades, delay ------------------------------------------------------------


def test_starts_and_ends_at_mid_stroke_at_rest_and_holds_there():
    hs = series([1.1, 4.3, 12.0], [0.01, 0.002, 0.0005], [0.3, 1.0, 2.0])
    front, rear = delayed_pair(hs, 0.1, (0.0, 8.0))
    ref = shape_reference(front, rear, options=ShapingOptions(fade_s=1.0))
    env = ref.envelope
    for rate in (1000.0, 977.0, 2500.0):
        s = ref.sample(rate)
        assert s.t_s[0] == 0.0 and s.t_s[-1] >= ref.duration_s - 1e-12
        for k in (0, -1):
            np.testing.assert_allclose(s.x_m[k], env.mid_stroke_m, atol=1e-15)
            np.testing.assert_allclose(np.c_[s.v_m_s[k], s.a_m_s2[k], s.j_m_s3[k]], 0.0, atol=1e-12)
    outside = ref.evaluate([-1.0, ref.duration_s + 0.5])
    np.testing.assert_allclose(outside[0], env.mid_stroke_m, atol=1e-15)
    np.testing.assert_allclose(outside[1:], 0.0, atol=1e-15)


def test_fades_are_smooth_derivatives_consistent_and_continuous():
    hs = series([2.0, 9.0], [0.008, 0.001], [0.5, 0.1])
    front, rear = delayed_pair(hs, 0.1, (0.0, 6.0))
    ref = shape_reference(front, rear, options=ShapingOptions(fade_s=0.8))
    rate = 20_000.0
    s = ref.sample(rate)
    sig = [s.x_m, s.v_m_s, s.a_m_s2, s.j_m_s3]
    # each signal is the derivative of the previous one (central differences, fine grid)
    for n in range(3):
        fd = np.gradient(sig[n], 1 / rate, axis=0)[2:-2]
        scale = np.abs(sig[n + 1]).max()
        np.testing.assert_allclose(fd, sig[n + 1][2:-2], atol=2e-4 * scale)
    # no jumps anywhere, in particular at the fade boundaries (tau = F and D - F)
    for n in range(4):
        step = np.abs(np.diff(sig[n], axis=0)).max()
        assert step < 5e-3 * np.abs(sig[n]).max(), n


def test_rear_is_the_front_delayed_exactly():
    hs = series([0.9, 3.1, 10.5, 17.0], [0.01, 0.002, 0.0008, 0.0002], [0.1, 0.2, 0.3, 0.4])
    delay = RigEnvelope().rear_delay_s(11.45)
    front, rear = delayed_pair(hs, delay, (0.0, 10.0))
    ref = shape_reference(front, rear, options=ShapingOptions(fade_s=1.0))
    assert ref.t_begin_s == pytest.approx(delay)  # the rear stays inside the fitted window
    assert ref.duration_s == pytest.approx(10.0 - delay)
    tau = np.linspace(1.2, ref.duration_s - 1.0, 2001)  # both fades fully open here
    r = ref.evaluate(tau)[:, :, 1]
    f = ref.evaluate(tau - delay)[:, :, 0]
    np.testing.assert_allclose(r[1:], f[1:], rtol=1e-10, atol=1e-12)
    # positions differ only by the two windows' means (a constant)
    np.testing.assert_allclose(r[0] - f[0], ref.scale * (ref.offset_m[0] - ref.offset_m[1]), atol=1e-12)
    assert ref.usage.rear_delay_s == pytest.approx(delay)


def test_two_channels_and_explicit_window():
    a = series([2.0], [0.01])
    b = series([3.0], [0.005])
    front, rear = channel_pair(a, b)
    with pytest.raises(InvalidInput, match="needs a window"):
        shape_reference(front, rear)
    ref = shape_reference(front, rear, options=ShapingOptions(start_s=10.0, end_s=15.0))
    assert (ref.t_begin_s, ref.duration_s) == (10.0, 5.0)
    # in the middle: mid + (source - mean), the mean over 5 whole periods of a cosine is 0
    tau = np.array([2.5])
    np.testing.assert_allclose(
        ref.evaluate(tau)[0, 0, 0], ref.envelope.mid_stroke_m + a.displacement(12.5), atol=1e-12
    )
    np.testing.assert_allclose(
        ref.evaluate(tau)[0, 0, 1], ref.envelope.mid_stroke_m + b.displacement(12.5), atol=1e-12
    )


def test_window_errors():
    hs = series([2.0], [0.01])
    front, rear = delayed_pair(hs, 0.1, (0.0, 5.0))
    with pytest.raises(InvalidInput, match="outside what the sources cover"):
        shape_reference(front, rear, options=ShapingOptions(start_s=0.0, end_s=5.0))
    with pytest.raises(InvalidInput, match="shorter than fade-in plus fade-out"):
        shape_reference(front, rear, options=ShapingOptions(fade_s=3.0))
    with pytest.raises(InvalidInput, match="delay"):
        delayed_pair(hs, -0.1)
    with pytest.raises(InvalidInput, match="fade_s must be > 0"):
        ShapingOptions(fade_s=0.0)


# ---- limits and refusals ------------------------------------------------------------------------------


def test_refuses_velocity_with_the_reason():
    # 12 mm at 9 Hz: v = 0.68 m/s > the 0.241 m/s limit, stroke fine
    front, rear = delayed_pair(series([9.0], [0.012]), 0.1, (0.0, 6.0))
    with pytest.raises(InvalidInput) as info:
        shape_reference(front, rear)
    msg = str(info.value.detail)
    assert "peak velocity 0.679" in msg and "exceeds the 0.241 m/s limit at scale 1" in msg
    assert "scale_to_velocity" in msg and "stroke" not in msg
    ok = shape_reference(front, rear, options=ShapingOptions(scale_to_velocity=True))
    assert ok.usage.scale_limited_by == "velocity"
    assert ok.usage.scale == pytest.approx(RigEnvelope().max_velocity_m_s / 0.6786, rel=0.01)
    assert max(ok.usage.peak_velocity_m_s) <= ok.envelope.max_velocity_m_s


def test_refuses_stroke_and_acceleration_with_reasons():
    front, rear = delayed_pair(series([0.25], [0.07]), 0.1, (0.0, 16.0))  # 70 mm > 57.5 mm available
    slow_fades = ShapingOptions(fade_s=2.0)
    with pytest.raises(
        InvalidInput, match=r"peak excursion 0\.07\d* m \(\w+\) leaves the stroke.*scale_to_fit"
    ) as info:
        shape_reference(front, rear, options=slow_fades)
    assert "velocity" not in str(info.value.detail)
    fitted = shape_reference(front, rear, options=ShapingOptions(fade_s=2.0, scale_to_fit=True))
    assert fitted.usage.scale_limited_by == "stroke"
    assert fitted.usage.excursion_pct == pytest.approx(100.0, abs=1e-6)

    env = RigEnvelope(max_acceleration_m_s2=5.0)
    front, rear = delayed_pair(series([6.0], [0.004]), 0.1, (0.0, 6.0))  # a = 5.7 m/s^2, v = 0.15 m/s
    with pytest.raises(
        InvalidInput,
        match=r"peak acceleration 5\.\d+ m/s\^2 \(\w+\) exceeds the 5 m/s\^2 limit.*scale_to_acceleration",
    ):
        shape_reference(front, rear, env)
    ok = shape_reference(front, rear, env, ShapingOptions(scale_to_acceleration=True))
    assert ok.usage.scale_limited_by == "acceleration"
    assert max(ok.usage.peak_acceleration_m_s2) <= 5.0


def test_several_violations_are_all_named():
    front, rear = delayed_pair(series([20.0], [0.1]), 0.1, (0.0, 6.0))
    with pytest.raises(InvalidInput) as info:
        shape_reference(front, rear)
    msg = str(info.value.detail)
    assert "excursion" in msg and "velocity" in msg and "acceleration" in msg


def test_target_peak_and_scale_options():
    hs = series([1.0, 2.5], [0.004, 0.002], [0.0, 1.0])
    front, rear = delayed_pair(hs, 0.1, (0.0, 10.0))
    ref = shape_reference(front, rear, options=ShapingOptions(target_peak_m=0.020))
    assert ref.usage.scale_limited_by == "target_peak"
    s = ref.sample(5000.0)
    assert np.abs(s.x_m - ref.envelope.mid_stroke_m).max() == pytest.approx(0.020, rel=1e-3)
    half = shape_reference(front, rear, options=ShapingOptions(scale=0.5))
    np.testing.assert_allclose(
        half.sample(100.0).x_m - 0.0625,
        0.5 * (shape_reference(front, rear).sample(100.0).x_m - 0.0625),
        atol=1e-15,
    )
    # a target beyond the velocity limit is refused unless velocity scaling is allowed
    fast = delayed_pair(series([6.0], [0.002]), 0.1, (0.0, 6.0))
    with pytest.raises(InvalidInput, match="velocity"):
        shape_reference(*fast, options=ShapingOptions(target_peak_m=0.02))
    capped = shape_reference(*fast, options=ShapingOptions(target_peak_m=0.02, scale_to_velocity=True))
    assert capped.usage.scale_limited_by == "velocity" and max(capped.usage.excursion_m) < 0.02
    flat = delayed_pair(HarmonicSeries(np.array([]), np.array([]), np.array([])), 0.1, (0.0, 5.0))
    with pytest.raises(InvalidInput, match="flat"):
        shape_reference(*flat, options=ShapingOptions(target_peak_m=0.01))


def test_usage_summary_matches_the_samples():
    hs = series([1.7, 6.0, 14.0], [0.008, 0.0015, 0.0002], [0.2, 0.5, 0.9])
    ref = shape_reference(*delayed_pair(hs, 0.1, (0.0, 12.0)))
    u = ref.usage
    s = ref.sample(10_000.0)
    mid = ref.envelope.mid_stroke_m

    def bracket(sampled, bound, rel):  # the summary is an upper bound, and a tight one
        assert bound * (1 - rel) <= sampled <= bound

    for i in range(2):
        bracket(s.x_m[:, i].max() - mid, u.x_max_m[i] - mid, 1e-4)
        bracket(mid - s.x_m[:, i].min(), mid - u.x_min_m[i], 1e-4)
        bracket(np.abs(s.x_m[:, i] - mid).max(), u.excursion_m[i], 1e-4)
        bracket(np.abs(s.v_m_s[:, i]).max(), u.peak_velocity_m_s[i], 1e-4)
        bracket(np.abs(s.a_m_s2[:, i]).max(), u.peak_acceleration_m_s2[i], 1e-3)
        assert np.abs(s.j_m_s3[:, i]).max() == pytest.approx(u.peak_jerk_m_s3[i], rel=2e-3)
    assert u.excursion_pct == pytest.approx(100 * max(u.excursion_m) / 0.0575)
    assert u.velocity_pct == pytest.approx(100 * max(u.peak_velocity_m_s) / u.max_velocity_m_s)
    assert u.duration_s == pytest.approx(11.9) and u.scale == 1.0 and u.scale_limited_by is None
    assert type(u).from_dict(u.to_dict()) == u


# ---- property: shaping never exceeds the limits ---------------------------------------------------------


@st.composite
def shaping_cases(draw):
    k = draw(st.integers(1, 6))
    freqs = draw(st.lists(st.floats(0.2, 35.0), min_size=k, max_size=k))
    amps = draw(st.lists(st.floats(1e-5, 0.2), min_size=k, max_size=k))
    phases = draw(st.lists(st.floats(0, 2 * np.pi), min_size=k, max_size=k))
    stroke = draw(st.floats(0.04, 0.3))
    env = RigEnvelope(
        stroke_m=stroke,
        margin_m=draw(st.floats(0.0, 0.2)) * stroke,
        max_velocity_m_s=draw(st.floats(0.02, 1.0)),
        max_acceleration_m_s2=draw(st.floats(1.0, 500.0)),
    )
    fade = draw(st.floats(0.1, 1.5))
    duration = draw(st.floats(2 * fade + 0.05, 8.0))
    opt = ShapingOptions(
        scale=draw(st.floats(0.05, 5.0)),
        target_peak_m=draw(st.one_of(st.none(), st.floats(1e-4, 0.1))),
        scale_to_fit=draw(st.booleans()),
        scale_to_velocity=draw(st.booleans()),
        scale_to_acceleration=draw(st.booleans()),
        fade_s=fade,
    )
    delay = draw(st.floats(0.0, 0.3))
    return series(freqs, amps, phases), env, opt, delay, duration


def _assert_within_limits(ref: ShapedReference, env: RigEnvelope, rate: float, times: np.ndarray) -> None:
    s = ref.sample(rate)
    ev = ref.evaluate(times)
    x = np.r_[s.x_m, ev[0]]
    v = np.r_[s.v_m_s, ev[1]]
    a = np.r_[s.a_m_s2, ev[2]]
    tol = 1e-12
    assert x.min() >= env.x_min_m - tol and x.max() <= env.x_max_m + tol
    assert np.abs(v).max() <= env.max_velocity_m_s * (1 + tol)
    assert np.abs(a).max() <= env.max_acceleration_m_s2 * (1 + tol)
    np.testing.assert_allclose(s.x_m[[0, -1]], env.mid_stroke_m, atol=1e-15)
    np.testing.assert_allclose(s.v_m_s[[0, -1]], 0.0, atol=1e-12)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(shaping_cases(), st.floats(700.0, 12_000.0), st.data())
def test_shaping_never_exceeds_the_limits(case, rate, data):
    hs, env, opt, delay, duration = case
    front, rear = delayed_pair(hs, delay, (0.0, duration + delay))
    try:
        ref = shape_reference(front, rear, env, opt)
    except InvalidInput as exc:
        # a refusal names a limit the request breaks, and only one the options did not allow to scale
        msg = str(exc.detail)
        assert any(w in msg for w in ("excursion", "velocity", "acceleration"))
        assert not (opt.scale_to_fit and "excursion" in msg)
        assert not (opt.scale_to_velocity and "velocity" in msg)
        assert not (opt.scale_to_acceleration and "peak acceleration" in msg)
        return
    times = np.array(data.draw(st.lists(st.floats(0.0, ref.duration_s), min_size=1, max_size=50)))
    _assert_within_limits(ref, env, rate, times)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(shaping_cases(), st.floats(700.0, 12_000.0), st.data())
def test_shaping_with_all_scaling_allowed_always_fits(case, rate, data):
    hs, env, opt, delay, duration = case
    opt = replace(opt, scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True)
    ref = shape_reference(*delayed_pair(hs, delay, (0.0, duration + delay)), env, opt)
    times = np.array(data.draw(st.lists(st.floats(0.0, ref.duration_s), min_size=1, max_size=50)))
    _assert_within_limits(ref, env, rate, times)
    u = ref.usage
    assert max(u.excursion_pct, u.velocity_pct, u.acceleration_pct) <= 100.0 + 1e-6
    if u.scale_limited_by in ("stroke", "velocity", "acceleration"):
        pct = {"stroke": u.excursion_pct, "velocity": u.velocity_pct, "acceleration": u.acceleration_pct}
        assert pct[u.scale_limited_by] == pytest.approx(100.0, abs=1e-5)


def test_limits_hold_between_check_grid_points():
    # content near the top of the band, checked at 2 kHz, evaluated at 200 kHz-equivalent points
    hs = series([24.7, 31.3], [0.0012, 0.0009], [0.3, 1.1])
    front, rear = delayed_pair(hs, 0.1, (0.0, 3.0))
    # a velocity limit that binds before the acceleration limit does for this content
    ref = shape_reference(front, rear, RigEnvelope(max_velocity_m_s=0.199), options=ALL_SCALING)
    tau = np.linspace(0.0, ref.duration_s, 600_001)
    ev = ref.evaluate(tau)
    env = ref.envelope
    assert np.abs(ev[1]).max() <= env.max_velocity_m_s
    assert np.abs(ev[1]).max() >= env.max_velocity_m_s * (1 - 2e-3)  # scaled to, not far below, the limit


# ---- sampling ---------------------------------------------------------------------------------------------


def test_sampling_chunks_line_up_and_rebuild_is_deterministic():
    hs = series([1.0, 5.0], [0.01, 0.002])
    front, rear = delayed_pair(hs, 0.1, (0.0, 6.0))
    ref = shape_reference(front, rear)
    full = ref.sample(1000.0)
    a = ref.sample(1000.0, end_s=2.5)
    b = ref.sample(1000.0, start_s=2.5005)
    np.testing.assert_array_equal(np.r_[a.t_s, b.t_s], full.t_s)
    np.testing.assert_array_equal(np.r_[a.x_m, b.x_m], full.x_m)
    again = ShapedReference.rebuild(
        ActuatorSource(hs, 0.0, (0.0, 6.0)),
        ActuatorSource(hs, 0.1, (0.0, 6.0)),
        ref.envelope,
        ref.parameters(),
    )
    for name in ReferenceSamples.FIELDS:
        np.testing.assert_array_equal(getattr(again.sample(1000.0), name), getattr(full, name))
    back = ReferenceSamples.from_npz_bytes(full.to_npz_bytes())
    np.testing.assert_array_equal(back.j_m_s3, full.j_m_s3)
    assert full.per_tick().shape == (full.t_s.size, 2, 4)
    np.testing.assert_array_equal(full.per_tick()[:, 1, 2], full.a_m_s2[:, 1])
    assert full.rate_hz == pytest.approx(1000.0)
    with pytest.raises(InvalidInput, match="rate"):
        ref.sample(0.0)
    with pytest.raises(InvalidInput, match="no samples"):
        ref.sample(1000.0, start_s=100.0)


def test_stroke_usage_with_an_off_centre_mid_stroke():
    env = RigEnvelope(mid_stroke_m=0.04)  # 35 mm below, 80 mm above (margins 5 mm)
    hs = series([0.3], [0.03])
    ref = shape_reference(*delayed_pair(hs, 0.0, (0.0, 10.0)), env, ShapingOptions(fade_s=2.0))
    u = ref.usage
    below = (env.mid_stroke_m - min(u.x_min_m)) / (env.mid_stroke_m - env.x_min_m)
    above = (max(u.x_max_m) - env.mid_stroke_m) / (env.x_max_m - env.mid_stroke_m)
    assert u.excursion_pct == pytest.approx(100 * max(below, above))
    assert u.excursion_available_m == pytest.approx(0.035)
    # 36 mm below mid does not fit; scaling to the stroke uses the short side to exactly 100 %
    deep = series([0.3], [0.036])
    with pytest.raises(InvalidInput, match="leaves the stroke"):
        shape_reference(*delayed_pair(deep, 0.0, (0.0, 10.0)), env, ShapingOptions(fade_s=2.0))
    fitted = shape_reference(
        *delayed_pair(deep, 0.0, (0.0, 10.0)), env, ShapingOptions(fade_s=2.0, scale_to_fit=True)
    )
    assert fitted.usage.excursion_pct == pytest.approx(100.0, abs=1e-6)
    assert min(fitted.usage.x_min_m) == pytest.approx(env.x_min_m, abs=1e-9)


def test_check_grid_follows_fast_content():
    # 120 Hz content: the 2 kHz default grid is raised to 40 points per period (4.8 kHz)
    hs = series([1.0, 120.0], [0.004, 2e-6], [0.0, 0.4])
    ref = shape_reference(*delayed_pair(hs, 0.0, (0.0, 4.0)), options=ALL_SCALING)
    assert ref.usage.check_rate_hz == pytest.approx(4800.0)
    ev = ref.evaluate(np.linspace(0.0, ref.duration_s, 400_001))
    assert np.abs(ev[2]).max() <= ref.envelope.max_acceleration_m_s2
    assert np.abs(ev[1]).max() <= ref.envelope.max_velocity_m_s
    slow = shape_reference(*delayed_pair(series([1.0], [0.004]), 0.0, (0.0, 4.0)))
    assert slow.usage.check_rate_hz == 2000.0


def test_overlong_references_are_refused():
    hs = series([1.0], [0.001])
    with pytest.raises(InvalidInput, match="longer than the 3600 s maximum"):
        shape_reference(*channel_pair(hs, hs), options=ShapingOptions(start_s=0.0, end_s=4000.0))


def test_velocity_scaling_alone_also_brings_the_stroke_in():
    # 80 mm at 1 Hz with a 0.1 m/s velocity limit: stroke refused at scale 1 (57.5 mm available),
    # but scaling to the velocity limit (v = 0.503 m/s -> scale 0.2) leaves 16 mm: it fits.
    front, rear = delayed_pair(series([1.0], [0.08]), 0.1, (0.0, 10.0))
    env = RigEnvelope(max_velocity_m_s=0.1)
    with pytest.raises(InvalidInput, match="leaves the stroke"):
        shape_reference(front, rear, env)
    ok = shape_reference(front, rear, env, ShapingOptions(scale_to_velocity=True, fade_s=1.0))
    assert ok.usage.scale_limited_by == "velocity"
    assert ok.usage.scale == pytest.approx(0.1 / (2 * np.pi * 0.08), rel=0.02)
    assert max(ok.usage.excursion_m) < env.excursion_available_m
    assert ok.usage.warnings == ()
    # and when velocity scaling is not enough for the stroke, the stroke is still refused
    tight = RigEnvelope(max_velocity_m_s=0.9)
    with pytest.raises(InvalidInput, match="leaves the stroke"):
        shape_reference(front, rear, tight, ShapingOptions(scale_to_velocity=True, fade_s=1.0))


def test_absurd_scale_is_accepted_with_a_warning():
    front, rear = delayed_pair(series([2.0], [0.005]), 0.1, (0.0, 6.0))
    tiny = shape_reference(front, rear, options=ShapingOptions(scale=1e-9))
    assert len(tiny.usage.warnings) == 1 and "barely move" in tiny.usage.warnings[0]
    assert shape_reference(front, rear).usage.warnings == ()
