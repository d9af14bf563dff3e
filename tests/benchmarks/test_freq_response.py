"""The closed-loop frequency-response estimate of benchmarks/freq_response.py (the robustness table and the
tuner's response requirement) against a known linear filter: scipy.signal.freqz is the oracle."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy import signal

from benchmarks.freq_response import Sweep, multisine, peak_ratio, response


def test_the_estimate_of_a_known_filter_is_its_frequency_response() -> None:
    sweep = Sweep(window_s=4.0, start_s=1.0, n_lines=20, seed=6)  # the tuner's sweep
    ref = multisine(sweep)
    mid = ref.x_m[0]
    # a resonant 2nd-order low-pass (40 Hz, zeta 0.2: peak ~2.5 near 38 Hz), as a peaking closed loop would be
    b, a = signal.bilinear(
        [(2 * np.pi * 40) ** 2], [1, 2 * 0.2 * 2 * np.pi * 40, (2 * np.pi * 40) ** 2], fs=1000.0
    )
    x = signal.lfilter(b, a, ref.x_m - mid, axis=0) + mid
    h = response(SimpleNamespace(ref_x_m=ref.x_m, x_m=x), sweep)
    _, h_true = signal.freqz(b, a, worN=sweep.lines_hz(), fs=1000.0)
    for i in range(2):
        np.testing.assert_allclose(h[i], h_true, rtol=1e-6)
    assert peak_ratio(h) == pytest.approx(np.max(np.abs(h_true)), rel=1e-6)
    assert 1.5 < peak_ratio(h) < 3.0  # the resonance is inside 0.5-40 Hz and seen


def test_lines_are_whole_periods_of_the_window_and_span_the_band() -> None:
    sweep = Sweep()
    f = sweep.lines_hz()
    np.testing.assert_allclose(f * sweep.window_s, np.round(f * sweep.window_s), atol=1e-9)
    assert f[0] == 0.5 and f[-1] == 40.0 and np.all(np.diff(f) > 0)
