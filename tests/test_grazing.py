"""Grazing torque crossings: a torque hump that touches the target between two samples.

The exact and the vectorised routes watch their events on a sample grid (2 ms and 10 ms); a
hump whose peak lies just above the target between two samples changes sign twice within one
step. Both routes must find that first crossing, not the next one a hundred milliseconds
later. The truth is a dense exact run (10 µs samples) without a stop.
"""
import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from nutrunner_lib.controllers.pi import PIGains, make_held_speed_loop
from nutrunner_lib.models import bolt as boltm
from nutrunner_lib.sim import batch, exact

DENSE = 1e-5


def _loop(P, k_p, k_i, k_nut, T_target=np.inf):
    return make_held_speed_loop(P.motor, P.drivetrain, P.hold, PIGains(k_p, k_i),
                                P.clamp_reference, P.U_max, k_nut=k_nut, T_target=T_target)


def _first_hump(P, k_p, k_i, k_nut):
    """The first local maximum of the sensed torque after the ramp, from a dense free run:
    (time, peak) or None."""
    free = exact.simulate_exact(_loop(P, k_p, k_i, k_nut), 0.4, step=DENSE * 4)
    t, T = free.result.time, free["T_sensed"]
    after = np.flatnonzero(t > P.clamp_reference.t_acc + 1e-3)
    k = after[(T[after] > T[after - 1]) & (T[after] > T[after + 1 - (after == t.size - 1)])]
    k = k[k < t.size - 1]
    if not k.size:
        return None
    return t[k[0]], T[k[0]]


def _truth(P, k_p, k_i, k_nut, target, t_peak):
    """The first time the dense free run's torque reaches ``target`` (linear interpolation on
    10 µs samples: exact to ~1e-9 s near a crossing of nonzero slope)."""
    free = exact.simulate_exact(_loop(P, k_p, k_i, k_nut), t_peak + 0.01, step=DENSE)
    t, T = free.result.time, free["T_sensed"]
    k = int(np.argmax(T >= target))
    return t[k - 1] + (target - T[k - 1]) * (t[k] - t[k - 1]) / (T[k] - T[k - 1])


def test_the_reported_case(P):
    """The issue's case: held tool, nut stiffness x 0.1, k_p 0.399, k_i 0.1189, 3.8291 N·m —
    the batch route used to stop at 0.0784 s, the exact and solver routes at 0.0538 s."""
    k_nut = 0.1 * boltm.nut_stiffness(P.bolt)
    k_p, k_i, target = 0.399, 0.1189, 3.8291
    truth = exact.simulate_exact(_loop(P, k_p, k_i, k_nut, target), 1.0).stop.t
    assert truth == pytest.approx(0.05379, abs=1e-5)
    b = batch.run_batch(batch.held_family(P), k_p, k_i, k_nut,
                        batch.Strategy("torque", T_target=target), t_max=2.0, coast=False)
    assert b.outcome[0] == "stopped"
    assert b.t_stop[0] == pytest.approx(truth, abs=1e-6)


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(k_p=st.floats(0.25, 0.6), k_i=st.floats(0.05, 0.4), stiffness=st.floats(0.05, 0.2),
       below=st.floats(1e-7, 1e-4))
def test_both_routes_find_a_grazing_crossing(P, k_p, k_i, stiffness, below):
    k_nut = stiffness * boltm.nut_stiffness(P.bolt)
    hump = _first_hump(P, k_p, k_i, k_nut)
    assume(hump is not None)
    t_peak, peak = hump
    target = peak - below                 # the peak is within 1e-4 N·m above the target
    truth = _truth(P, k_p, k_i, k_nut, target, t_peak)
    assume(truth > P.clamp_reference.t_acc + 1e-3)
    run = exact.simulate_exact(_loop(P, k_p, k_i, k_nut, target), 2.0)
    assert run.stop.reached
    assert run.stop.t == pytest.approx(truth, abs=1e-6)
    b = batch.run_batch(batch.held_family(P), k_p, k_i, k_nut,
                        batch.Strategy("torque", T_target=target), t_max=2.0, coast=False)
    assert b.outcome[0] == "stopped"
    assert b.t_stop[0] == pytest.approx(truth, abs=1e-6)
    assert b.t_stop[0] == pytest.approx(run.stop.t, abs=1e-6)


def test_a_hump_just_below_the_target_is_no_crossing(P):
    """The refinement does not invent events: a hump 1e-4 N·m below the target is passed by
    (both routes stop at the later, real crossing)."""
    k_nut = 0.1 * boltm.nut_stiffness(P.bolt)
    k_p, k_i = 0.399, 0.1189
    t_peak, peak = _first_hump(P, k_p, k_i, k_nut)
    target = peak + 1e-4
    run = exact.simulate_exact(_loop(P, k_p, k_i, k_nut, target), 2.0)
    assert run.stop.t > t_peak + 0.01
    b = batch.run_batch(batch.held_family(P), k_p, k_i, k_nut,
                        batch.Strategy("torque", T_target=target), t_max=2.0, coast=False)
    assert b.t_stop[0] == pytest.approx(run.stop.t, abs=1e-6)
    assert dataclasses.replace(run.loop, T_target=np.inf).T_target == np.inf
