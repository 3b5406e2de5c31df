"""The rest check shared by the fault matrix and the sweeps (hfvc/stops.py), on synthetic logs
with a known answer: a stop at t = 1 s, then the contact point's motion of each case."""
import math

import numpy as np
import pytest

from hfvc import stops

DT = 1e-3


def log_with(vx):
    """A 3 s log: engaged until 1 s, then stopping (state 2); contact velocity vx along x."""
    t = np.arange(len(vx)) * DT
    return {"t": t, "state": np.where(t < 1.0, 1, 2), "stop_reason": np.where(t < 1.0, 0, 6),
            "xc_dot_x": np.asarray(vx, float), "xc_dot_y": np.zeros(len(t)), "xc_dot_z": np.zeros(len(t))}


def rest_of(vx):
    (s,) = stops.stops(log_with(vx))
    assert s["t"] == pytest.approx(1.0)
    return s["rest"]


t = np.arange(3000) * DT
after = np.clip(t - 1.0, 0.0, None)


def test_a_clean_stop_rests_when_its_speed_has_fallen():
    # 0.2 m/s decaying with a 20 ms time constant: below 5 mm/s after 20 ms ln(40) = 74 ms; the
    # centred mean trails it by less than half the window
    v = np.where(t < 1.0, 0.2, 0.2 * np.exp(-after / 0.02))
    assert 0.07 <= rest_of(v) <= 0.13


def test_the_hands_tremor_on_a_held_arm_is_rest():
    # 0.1 mm at 9 Hz: a peak of 5.7 mm/s, above REST_SPEED, but no displacement
    v = np.where(t < 1.0, 0.0, 2 * math.pi * 9 * 1e-4 * np.cos(2 * math.pi * 9 * t))
    assert v[t >= 1.0].max() > stops.REST_SPEED
    assert rest_of(v) <= 0.06


def test_a_drift_is_never_rest():
    assert math.isinf(rest_of(np.where(t < 1.0, 0.1, 0.006)))


@pytest.mark.parametrize("hz", [10.0, 20.0])
def test_an_oscillation_the_average_cancels_is_not_rest(hz):
    # 2 mm at 10 Hz or 20 Hz: the 100 ms average is ~0, the peak is 126 or 251 mm/s
    v = np.where(t < 1.0, 0.0, 2 * math.pi * hz * 2e-3 * np.cos(2 * math.pi * hz * t))
    assert math.isinf(rest_of(v))


def test_the_force_cap_holds_for_each_hand():
    # with a second hand (human2.*) the true force of a row is the larger of the two; without one
    # (or where the second is not logged, NaN) it is F_norm
    one = {"F_norm": np.array([1.0, 2.0, 3.0])}
    assert stops.true_force(one).tolist() == [1.0, 2.0, 3.0]
    two = np.zeros(3, dtype=[("F_norm", "f8"), ("F2_norm", "f8")])
    two["F_norm"], two["F2_norm"] = [1.0, 2.0, 3.0], [5.0, np.nan, 0.0]
    assert stops.true_force(two).tolist() == [5.0, 2.0, 3.0]
