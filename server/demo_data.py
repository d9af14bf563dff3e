"""Demo recordings for an empty database: synthetic motorcycle rides over three road surfaces.

Each ride is front and rear vertical frame acceleration [m/s^2] of a Honda Monkey class motorcycle
(quarter-car parameters of ../shared/paper/RIG-DEFAULTS.md, outside the repository) driven over an
ISO 8608 random road at constant speed, sampled at 256 Hz for 40 s. The road is periodic over the
ride length, so the quarter-car response is computed exactly (steady state) in the frequency domain;
the rear wheel sees the same road wheelbase / speed later (an exact fractional delay there too).
Paving stones add two speed bumps. Sensor noise 0.02 m/s^2 rms. Nothing is read from disk:
the rides are written as CSV in memory and stored through the normal upload path
(reader, quality checks, service), so they look exactly like uploaded files.
"""

from __future__ import annotations

import hashlib
import io
import logging
from dataclasses import dataclass

import numpy as np
from sqlalchemy import func, select

from roadlab_core.signal.road_profile import iso8608_profile
from server.config import get_settings
from server.db import new_session
from server.recordings.models import Recording
from server.recordings.readers import read_recording
from server.recordings.schemas import RecordingCreate
from server.recordings.service import create_recording

log = logging.getLogger(__name__)

SAMPLE_RATE_HZ = 256.0
DURATION_S = 40.0
WHEELBASE_M = 1.145  # Honda Monkey 125
NOISE_RMS_M_S2 = 0.02


@dataclass(frozen=True)
class QuarterCar:
    """Linear quarter car: sprung/unsprung masses [kg], suspension and tyre stiffness [N/m] and damping [N s/m]."""

    sprung_kg: float
    unsprung_kg: float
    k_susp_n_m: float
    c_susp_n_s_m: float
    k_tyre_n_m: float
    c_tyre_n_s_m: float

    def accel_response(self, freq_hz: np.ndarray) -> np.ndarray:
        """Complex transfer function road displacement [m] -> sprung-mass acceleration [m/s^2]."""
        s = 2j * np.pi * freq_hz
        susp = self.c_susp_n_s_m * s + self.k_susp_n_m
        tyre = self.c_tyre_n_s_m * s + self.k_tyre_n_m
        den = (self.sprung_kg * s**2 + susp) * (self.unsprung_kg * s**2 + susp + tyre) - susp**2
        return s**2 * susp * tyre / den


# RIG-DEFAULTS (../shared/paper/): 84 kg sprung split 47/53, unsprung 8/12 kg, wheel rate 6/15 kN/m, damping 600/1000,
# tyres 110/130 kN/m with 100 N s/m.
FRONT = QuarterCar(0.47 * 84.0, 8.0, 6e3, 600.0, 110e3, 100.0)
REAR = QuarterCar(0.53 * 84.0, 12.0, 15e3, 1000.0, 130e3, 100.0)


@dataclass(frozen=True)
class DemoRide:
    name: str
    surface: str
    iso_class: str
    speed_m_s: float
    seed: int
    bumps: int
    tags: tuple[str, ...]
    notes: str


RIDES = (
    DemoRide(
        "Demo: cobblestones 20 km/h",
        "cobblestones",
        "D",
        20 / 3.6,
        11,
        0,
        ("demo", "cobblestones", "durability"),
        "Old town cobblestone street, dry. Synthetic (ISO 8608 class D).",
    ),
    DemoRide(
        "Demo: paving stones 30 km/h with speed bumps",
        "paving stones",
        "C",
        30 / 3.6,
        12,
        2,
        ("demo", "paving stones", "speed bumps"),
        "Residential street, two speed bumps. Synthetic (ISO 8608 class C).",
    ),
    DemoRide(
        "Demo: asphalt 50 km/h",
        "asphalt",
        "B",
        50 / 3.6,
        13,
        0,
        ("demo", "asphalt", "baseline"),
        "Country road, good asphalt. Synthetic (ISO 8608 class B).",
    ),
)


def _road(ride: DemoRide, n: int) -> np.ndarray:
    """Road elevation [m] under the front wheel at each sample, periodic over the ride."""
    dx = ride.speed_m_s / SAMPLE_RATE_HZ
    _, z = iso8608_profile(ride.iso_class, n * dx, dx, seed=ride.seed)
    z = z[:n]
    x = np.arange(n) * dx
    for k in range(ride.bumps):  # half-cosine bumps 40 mm high, 1.0 m long
        x0 = (k + 1) * n * dx / (ride.bumps + 1)
        inside = np.abs(x - x0) < 0.5
        z[inside] += 0.02 * (1 + np.cos(2 * np.pi * (x[inside] - x0) / 1.0))
    return z


def ride_accelerations(ride: DemoRide) -> tuple[np.ndarray, np.ndarray]:
    """Front and rear frame acceleration [m/s^2], (N,) each, N = DURATION_S x SAMPLE_RATE_HZ."""
    n = int(DURATION_S * SAMPLE_RATE_HZ)
    road = _road(ride, n)
    spectrum = np.fft.rfft(road)
    f = np.fft.rfftfreq(n, 1.0 / SAMPLE_RATE_HZ)
    delay_s = WHEELBASE_M / ride.speed_m_s
    front = np.fft.irfft(spectrum * FRONT.accel_response(f), n)
    rear = np.fft.irfft(spectrum * REAR.accel_response(f) * np.exp(-2j * np.pi * f * delay_s), n)
    rng = np.random.default_rng(ride.seed + 1000)
    return front + NOISE_RMS_M_S2 * rng.normal(size=n), rear + NOISE_RMS_M_S2 * rng.normal(size=n)


def ride_csv(ride: DemoRide) -> bytes:
    front, rear = ride_accelerations(ride)
    t = np.arange(front.size) / SAMPLE_RATE_HZ
    buf = io.StringIO()
    buf.write("time [s],az_front [m/s^2],az_rear [m/s^2]\n")
    np.savetxt(buf, np.column_stack([t, front, rear]), delimiter=",", fmt=["%.6f", "%.6f", "%.6f"])
    return buf.getvalue().encode()


def seed_demo_data(*, force: bool = False) -> int:
    """Insert the demo rides when the database has no recordings and ROADLAB_DEMO_DATA is true.

    Returns the number of recordings inserted (0 when switched off or not empty).
    """
    if not (force or get_settings().demo_data):
        return 0
    with new_session() as session:
        if session.scalar(select(func.count()).select_from(Recording)):
            return 0
        for ride in RIDES:
            data = ride_csv(ride)
            filename = f"demo-{ride.surface.replace(' ', '-')}.csv"
            parsed = read_recording(io.BytesIO(data), filename)
            meta = RecordingCreate(
                name=ride.name,
                road_surface=ride.surface,
                vehicle="Honda Monkey 125 (synthetic)",
                speed_m_s=round(ride.speed_m_s, 3),
                sensor_locations={"az_front": "frame above front axle", "az_rear": "frame above rear axle"},
                notes=ride.notes,
                tags=list(ride.tags),
            )
            create_recording(
                session,
                parsed,
                meta,
                original_filename=filename,
                sha256=hashlib.sha256(data).hexdigest(),
                size_bytes=len(data),
            )
        session.commit()
    log.info("loaded %d demo recordings", len(RIDES))
    return len(RIDES)
