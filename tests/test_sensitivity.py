"""Task 16: elasticities against closed forms, the vectorised study against the notebooks' own
routes, refused perturbations, unreached runs reported as such, a reproducible Monte Carlo, and
the loader's checks of the plausible ranges."""
import numpy as np
import pytest

from nutrunner_lib import ParameterError, load
from nutrunner_lib.params import variant
from nutrunner_lib.studies import results
from nutrunner_lib.studies import sensitivity as sens
from nutrunner_lib.studies import tightening as tg


@pytest.fixture(scope="module")
def small(P):
    """One shared study: every estimate one at a time, and a small Monte Carlo."""
    return sens.study(P, samples=60, seed=7)


def _closed_form_stall(Q):
    """Stall torque at the nut, written out: n_s^2 k_M U_N / R (task 8)."""
    return Q.gear.n_stage ** 2 * Q.motor.k_M * Q.ratings.U_N / Q.motor.R


@pytest.mark.parametrize("rel", [0.2, 0.01])
def test_elasticity_of_the_stall_torque_against_the_gear_ratio_and_the_resistance(P, rel):
    """The log-log slope of the closed form over the same steps as the library's: the stage
    ratio enters squared, the resistance inversely, so the elasticities are 2 and -1 over any
    step (a secant's would be 2 and -1/(1 - s^2))."""
    oat = sens.one_at_a_time(P, ["gear.n_stage", "motor.R"], rel=rel)
    for key, exponent in (("gear.n_stage", 2), ("motor.R", -1)):
        x0 = P.si(key)
        lo, hi = (variant(P, {key: x0 * (1 + sign * rel)}, design_rules=False)
                  for sign in (-1, 1))
        slope = np.log(_closed_form_stall(hi) / _closed_form_stall(lo)) / np.log(
            (1 + rel) / (1 - rel))
        assert oat.elasticity("T_stall_nut", key) == pytest.approx(slope, rel=1e-12)
        assert slope == pytest.approx(exponent, rel=1e-12)
    # the nut torque at 24 V of task 8 is the same closed form
    assert oat.nominal.values["T_stall_nut"][0] == pytest.approx(tg.steady_clamp_24V(P)[0])


def test_the_1V_speeds_against_the_resistance_follow_their_closed_form(P):
    """omega_motor = k_M u / (k_M k_E + R b_total): its elasticity in R from the formula."""
    rel = 0.05
    oat = sens.one_at_a_time(P, ["motor.R"], rel=rel)

    def w1(Q):
        m, d = Q.motor, Q.drivetrain
        # steady state: the motor torque k_M (u - k_E w1)/R balances the dampers at the motor
        b = m.b + (d.d_j / d.n ** 2)          # the nut damper seen at the motor (rigid in steady)
        return m.k_M / (m.k_M * m.k_E + m.R * b)

    lo, hi = (variant(P, {"motor.R": P.motor.R * (1 + s * rel)}) for s in (-1, 1))
    slope = np.log(w1(hi) / w1(lo)) / np.log((1 + rel) / (1 - rel))
    assert oat.nominal.values["omega_motor_1V"][0] == pytest.approx(w1(P), rel=1e-12)
    assert oat.elasticity("omega_motor_1V", "motor.R") == pytest.approx(slope, rel=1e-9)


def test_a_result_and_its_reciprocal_have_opposite_elasticities(small):
    """The tightenings per charge are the battery's energy over the cycle's, V·Q/((1 + s) E):
    in logarithms their elasticities are exact opposites for every estimate (a secant's are
    not: over ±33 % of the friction they were -0.727 and +0.681)."""
    oat = small.oat
    moved = 0
    for inp in oat.inputs:
        e_E = oat.elasticity("E_tightening", inp.key)
        e_N = oat.elasticity("n_tightenings", inp.key)
        if np.isnan(e_E):
            continue
        assert e_N == pytest.approx(-e_E, rel=1e-9, abs=1e-12), inp.key
        moved += abs(e_E) > sens.NEGLIGIBLE
    assert moved >= 3


def test_study_covers_every_estimate_and_only_those(P, small):
    estimates = {e.key for e in P.entries if e.is_estimate}
    assert estimates == {e.key for e in P.entries if e.has_range}
    assert {i.key for i in small.oat.inputs} == estimates | {sens.FRICTION_KEY}
    assert {e.key for e in P.entries if e.is_assumption} <= estimates
    assert {"operator.m", "operator.d", "operator.k"} <= estimates      # the substitutes
    for inp in small.oat.inputs:
        assert inp.low <= inp.value <= inp.high and inp.reasoning


def test_an_estimate_outside_the_model_has_elasticity_exactly_zero(small):
    """The scatter of task 13 and the run-down turns enter no headline result of tasks 6-12:
    the designs are identical, and so are the results, bit for bit."""
    for key in ("scatter.yield_cov", "scatter.stiffness_cov", "rundown.turns_high",
                "bolt.plastic_ratio"):
        for r in sens.RESULTS:
            assert small.oat.elasticity(r.name, key) == 0.0
    # and steady states do not see any inertia
    for inp in small.oat.inputs:
        assert small.oat.elasticity("omega_nut_1V", inp.key) == 0.0


def test_vectorised_designs_match_the_notebooks_scalar_routes(P):
    """Every estimate at its high end (then its low end): the study's vectorised evaluation
    against headline() — the solver with its event, the energy ledger, the sampled rebound."""
    for end in ("high", "low"):
        Q = sens.perturb(P, {i.key: getattr(i, end) for i in sens.inputs(P)})
        ev = sens.evaluate([Q])
        ref = sens.headline(Q)
        for r in sens.RESULTS:
            # the tool angle: located between samples here, sampled by the solver route there
            tol = 1e-4 if r.name == "tool_angle_max" else 1e-8
            assert ev.values[r.name][0] == pytest.approx(ref["values"][r.name], rel=tol), r.name
        assert ev.values["tool_angle_max"][0] >= ref["values"]["tool_angle_max"] * (1 - 1e-9)
        assert ev.stress_final[0] == pytest.approx(ref["stress_final"], rel=1e-8)
        for run in sens.RUNS:
            assert ev.reached[run][0] == ref["reached"][run]
            assert ev.i_max[run][0] == pytest.approx(ref["i_max"][run], rel=1e-3)


def test_nominal_matches_the_key_results(P, small):
    data = results.compute(P, studies=False)["results"]
    for r in sens.RESULTS:
        if not r.key:
            continue
        mine = small.oat.nominal.values[r.name][0]
        mine = np.floor(mine) if r.whole else mine
        tol = 1e-4 if r.name == "tool_angle_max" else 1e-9
        assert mine == pytest.approx(data[r.key], rel=tol), r.name


def test_a_perturbation_outside_its_range_is_refused(P):
    with pytest.raises(ParameterError, match=r"gear.r_g = 0.025 m is outside its stated "
                                             r"plausible range \[0.014, 0.02\] m"):
        sens.perturb(P, {"gear.r_g": 0.025})
    with pytest.raises(ParameterError, match=r"bolt.mu = 0.25 .*range \[0.1, 0.2\]"):
        sens.perturb(P, {"bolt.mu": 0.25})
    with pytest.raises(ParameterError, match="operator.k .* outside its stated plausible"):
        sens.one_at_a_time(P, ["operator.k"], rel=0.5)
    with pytest.raises(ParameterError, match="battery.mass = .* outside its stated"):
        variant(P, {"battery.mass": 2.0})
    with pytest.raises(ParameterError, match="motor.R' states no plausible range"):
        sens.one_at_a_time(P, ["motor.R"])
    with pytest.raises(ParameterError, match=r"motor.R: value = -1.0 Ω: expected a finite "
                                             r"number > 0"):
        sens.perturb(P, {"motor.R": -1.0})
    with pytest.raises(ParameterError, match="unknown key 'gear.rg'"):
        sens.perturb(P, {"gear.rg": 0.015})
    # within the range, and a what-if on a sourced value, are fine
    assert sens.perturb(P, {"gear.r_g": 0.02}).stage.r_g == 0.02
    assert sens.perturb(P, {"motor.R": 2.0}).motor.R == 2.0


def test_a_perturbed_design_is_rebuilt_like_loaded_data(P):
    """A new gear geometry moves the inertias, a new battery mass the hold, as the loader would
    compute them from data/ saying so."""
    Q = sens.perturb(P, {"gear.r_g": 0.02, "battery.mass": 0.7})
    assert Q.drivetrain.J_1 > P.drivetrain.J_1 and Q.drivetrain.J_2 == P.drivetrain.J_2
    assert Q.hold.J_T == pytest.approx(P.hold.J_T + 0.1 * P.body.r_battery ** 2)
    assert Q.entry("gear.r_g").value == pytest.approx(20.0) and Q.si("gear.r_g") == 0.02
    assert P.stage.r_g == 0.016                       # the original is untouched


def test_an_unreached_run_is_reported_as_not_reached_never_as_a_number(P):
    """A 25 N·m target raised above the stall torque: task 9's run cannot reach it. Its
    results are NaN and flagged, its elasticities say why, the conclusion fails; the other
    runs are unaffected."""
    Q = variant(P, {"task09.T_target": 1.2 * tg.steady_clamp_24V(P)[0]})
    oat = sens.one_at_a_time(Q, ["battery.mass"])
    ev = oat.nominal
    assert not ev.reached["task09"][0] and ev.reached["task10"][0] and ev.reached["task11"][0]
    assert ev.outcome["task09"][0] != "target reached"
    assert np.isnan(ev.values["t_stop"][0]) and np.isnan(ev.values["angle_stop"][0])
    assert ev.row(0)["t_stop"] is None and ev.row(0)["E_tightening"] is not None
    assert np.isnan(oat.elasticity("t_stop", "battery.mass"))
    assert oat.status("t_stop", "battery.mass").startswith("not reached (task 9) at the "
                                                           "nominal")
    assert oat.status("E_tightening", "battery.mass") == "ok"
    assert not ev.conclusions["reaches_target"][0]


def test_unreached_elasticities_are_left_out_of_the_key_results(P, monkeypatch):
    Q = variant(P, {"task09.T_target": 1.2 * tg.steady_clamp_24V(P)[0]})
    oat = sens.one_at_a_time(Q, ["battery.mass", "operator.k"])
    mc = sens.monte_carlo(Q, samples=8, seed=3)
    monkeypatch.setattr(sens, "study_of", lambda _P: sens.Study(oat, mc, 0.0))
    res = {}
    results._sensitivity_results(Q, res)
    assert "task16.elasticity.t_stop.operator.k" not in res
    assert res["task16.elasticity.tool_angle_max.operator.k"] < 0
    assert res["task16.elasticities_not_computed"] == 2 * 2            # t_stop, angle_stop
    assert res["task16.conclusions_held_pct.reaches_target"] == 0.0
    text = results.as_table({"parameters": {}, "results": res})
    assert "top driver of tool_angle_max" in text and "t_stop" not in text


def test_a_saturating_run_goes_to_the_scalar_route(P):
    """The batch route has no saturated mode: a design whose run saturates is evaluated by the
    exact scalar route, which follows the voltage limit to the target."""
    Q = variant(P, {"task09.T_target": 40.0})
    ev = sens.evaluate([Q])
    assert ev.route[0] == "scalar"
    run = tg.clamp_run(Q, Q.clamp_pi_gains, mu=0.0, method="exact")
    assert run.stop.reached and ev.reached["task09"][0]
    assert ev.values["t_stop"][0] == pytest.approx(run.stop.t, rel=1e-12)
    assert not ev.conclusions["within_limits"][0]


def test_stalls_of_perturbed_designs_end_as_stalls_on_the_exact_route(P):
    """Drawn designs with a target above the stall torque: the exact route (the study's
    fallback) certifies each stall. A bracket whose ends the exact solution puts on one side of
    zero (a voltage limit grazed near the stall) once sent the locator to a negative time,
    where a stiff loop's exponential overflows."""
    import warnings

    Q = variant(P, {"task09.T_target": 1.2 * tg.steady_clamp_24V(P)[0]})
    _, _, designs = sens._draws(Q, 8, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for D in designs:
            run = tg.clamp_run(D, D.clamp_pi_gains, mu=0.0, method="exact")
            assert run.stop.reason.startswith("not reached (stalled: settles at")
            assert all(t >= 0 for t, _ in run.result.info["switches"])
            assert np.all(np.diff(run.result.time) > 0)


def test_monte_carlo_is_reproducible_from_its_seed(P):
    a = sens.monte_carlo(P, samples=24, seed=11)
    b = sens.monte_carlo(P, samples=24, seed=11)
    c = sens.monte_carlo(P, samples=24, seed=12)
    np.testing.assert_array_equal(a.draws, b.draws)
    for r in sens.RESULTS:
        np.testing.assert_array_equal(a.evaluation.values[r.name], b.evaluation.values[r.name])
    assert not np.array_equal(a.draws, c.draws)
    # every draw within the ranges, every estimate drawn
    lows = np.array([i.low for i in a.inputs])
    highs = np.array([i.high for i in a.inputs])
    assert np.all((a.draws >= lows) & (a.draws <= highs))
    assert np.all(np.ptp(a.draws, axis=0) > 0)


def test_study_defaults_come_from_data(P, small):
    assert P.design.task16.samples >= 2000
    assert small.mc.samples == 60 and small.mc.seed == 7
    s = sens.monte_carlo(P, samples=5)
    assert s.seed == P.design.task16.seed


def test_conclusions_and_flips_follow_their_definitions(P, small):
    ev = small.mc.evaluation
    draws = {i.key: small.mc.draws[:, k] for k, i in enumerate(small.mc.inputs)}
    np.testing.assert_array_equal(ev.conclusions["stage_ratio_practical"],
                                  P.gear.n_stage <= draws["gear.n_stage_max"])
    bound = P.design.task16.tool_angle_bound
    np.testing.assert_array_equal(ev.conclusions["tool_angle_bound"],
                                  ev.values["tool_angle_max"] <= bound)
    assert small.mc.held_pct("stage_ratio_practical") == pytest.approx(
        100 * np.mean(ev.conclusions["stage_ratio_practical"]))
    # one at a time: the low end of the stage limit lies below the chosen ratio
    assert ("stage_ratio_practical", "low", False) in small.oat.flips("gear.n_stage_max")
    for c in sens.CONCLUSIONS:
        assert small.oat.nominal.conclusions[c.name][0]
    # task 10's utilisation rule, judged on the same stress as the yield: it is the stricter
    held, nu = ev.reached["task11"], P.design.task10.yield_fraction
    np.testing.assert_array_equal(ev.conclusions["within_utilisation"],
                                  held & (ev.stress_final <= nu * P.bolt.R_p02))
    assert not np.any(ev.conclusions["within_utilisation"] & ~ev.conclusions["below_yield"])


def test_the_studys_stress_at_the_friction_low_end_is_task_11s(P, small):
    """The utilisation the study judges at the low end of the friction range is the number
    task 11 prints for the held tool there, by its own route (the scalar exact run and its
    rebound, against the vectorised batch)."""
    k = small.oat.index("bolt.mu")
    assert small.oat.inputs[k].low == P.design.friction.low
    scalar = tg.held_final_equivalent_stress(P, P.design.task10.T_target_reduced,
                                             P.design.friction.low)
    assert small.oat.low.stress_final[k] == pytest.approx(scalar, rel=1e-5)


def test_a_utilisation_below_the_bolts_stress_fails_that_conclusion_alone(P):
    """Task 10's rule with ν set below the nominal design's stress after the overrun (held by
    the operator): that conclusion fails, the bolt is still below yield."""
    ev = sens.evaluate([P])
    ratio = ev.stress_final[0] / P.bolt.R_p02
    assert 0.5 < ratio < P.design.task10.yield_fraction
    Q = variant(P, {"task10.yield_fraction": 0.98 * ratio})
    cq = sens.evaluate([Q]).conclusions
    assert not cq["within_utilisation"][0] and cq["below_yield"][0]
    assert ev.conclusions["within_utilisation"][0]


def test_findings_name_the_top_drivers_from_the_values(small):
    lines = sens.findings(small)
    top = sens.overall_ranking(small.oat)
    assert top[0][0] in lines[0] and f"{top[0][1]:.3g}" in lines[0]
    for r in sens.RESULTS:
        line = next(line for line in lines if f"[{r.name}]" in line)
        drivers = small.top(r.name)
        if drivers:
            assert drivers[0][0] in line and f"{drivers[0][1]:.3g}" in line
        else:
            assert "no estimate moves it" in line


# --- the loader's checks of the plausible ranges ------------------------------------------------

R_G = '[gear.r_g]\nvalue = 16\nunit = "mm"'


@pytest.mark.parametrize("old, new, pattern", [
    ("low = 14\nhigh = 20", "low = 17\nhigh = 20",
     r"parameters.toml:\d+: gear.r_g: plausible range \[17, 20\] mm does not contain the value"),
    ("low = 14\nhigh = 20", "low = 20\nhigh = 14", r"gear.r_g: plausible range \[20, 14\] mm: "
                                                   r"expected low < high"),
    ("low = 14\nhigh = 20", "low = 14", r"gear.r_g: the plausible range needs both"),
    ("low = 14\nhigh = 20", "", r"gear.r_g: an estimate needs a plausible range in one form"),
    ("low = 14\nhigh = 20", "low = 14\nhigh = 20\nspread_rel = 0.1",
     r"gear.r_g: an estimate needs a plausible range in one form.*got \['spread_rel', "
     r"'low/high'\]"),
    ("low = 14\nhigh = 20", 'low = "14"\nhigh = 20', r"gear.r_g: low = '14': expected a finite"),
    ("low = 14\nhigh = 20", "spread_rel = 1.5", r"gear.r_g: spread_rel = 1.5: expected a "
                                                r"fraction in \(0, 1\)"),
    ("low = 14\nhigh = 20", "spread_abs = -2", r"gear.r_g: spread_abs = -2.0 mm: expected > 0"),
    ("low = 1.15\nhigh = 1.4", "low = 0.9\nhigh = 1.4",
     r"gear.C_gr: range end low: value = 0.9: expected a finite number > 1$"),
    ('range_reasoning = """From a gearhead', 'range_note = """From a gearhead',
     r"gear.r_g: unknown field\(s\) \['range_note'\]"),
])
def test_bad_ranges_name_file_line_key_and_expectation(data_copy, old, new, pattern):
    facts, design, edit = data_copy
    text = facts.read_text(encoding="utf-8")
    start = text.index(R_G) if "gear.C_gr" not in pattern else text.index("[gear.C_gr]")
    facts.write_text(text[:start] + text[start:].replace(old, new, 1), encoding="utf-8")
    with pytest.raises(ParameterError, match=pattern) as info:
        load(facts, design)
    assert "\n" not in str(info.value)


def test_range_reasoning_is_required(data_copy):
    facts, design, edit = data_copy
    edit("facts", 'range_reasoning = "The 12-16 mm of the reasoning above: shafts that carry '
                  '50 N·m with margin."', "")
    with pytest.raises(ParameterError, match=r"shaft.d: the plausible range needs a "
                                             r"'range_reasoning'"):
        load(facts, design)


def test_a_range_on_a_sourced_value_is_refused(data_copy):
    facts, design, edit = data_copy
    edit("facts", 'source = "FAULHABER 3268 G 024 BX4 data sheet, row 2"',
         'source = "FAULHABER 3268 G 024 BX4 data sheet, row 2"\nspread_rel = 0.1\n'
         'range_reasoning = "tolerance"')
    with pytest.raises(ParameterError, match=r"parameters.toml:\d+: motor.R: \['spread_rel', "
                                             r"'range_reasoning'\]: a plausible range is stated "
                                             r"only for an estimate"):
        load(facts, design)
    with pytest.raises(ParameterError, match=r"design.toml:\d+: gear.n_stage: unknown field"):
        facts2, design2, edit2 = facts, design, edit
        edit("facts", "spread_rel = 0.1\nrange_reasoning = \"tolerance\"", "")
        edit2("design", 'symbol = "n_s"', 'symbol = "n_s"\nlow = 8\nhigh = 10')
        load(facts2, design2)


def test_relative_and_absolute_spreads_give_their_ranges(data_copy):
    facts, design, edit = data_copy
    text = facts.read_text(encoding="utf-8")
    start = text.index(R_G)
    text = text[:start] + text[start:].replace("low = 14\nhigh = 20", "spread_abs = 2", 1)
    facts.write_text(text, encoding="utf-8")
    e = load(facts, design).entry("gear.r_g")
    assert (e.low, e.high) == (14.0, 18.0)
    assert (e.si_low, e.si_high) == pytest.approx((0.014, 0.018), rel=1e-12)
    k = load(facts, design).entry("operator.k")
    assert (k.low, k.high) == pytest.approx((0.7 * 2314.84, 1.3 * 2314.84), rel=1e-12)


def test_a_held_stop_within_a_long_ramp_matches_the_scalar_routes(P):
    # a student's 5 s ramp: the held run stops while the reference still accelerates, and the
    # study's second pass ends its ramp there (it ran a negative drive stage and refused)
    Q = sens.perturb(P, {"task07.t_acc": 5.0})
    ev = sens.evaluate([Q])
    ref = sens.headline(Q)
    assert ev.route[0] == "vectorised" and ev.values["t_stop"][0] < 5.0
    for r in sens.RESULTS:
        # the energy: the second pass's quadrature over the 5 s ramp, to 1e-7
        tol = 1e-4 if r.name == "tool_angle_max" else 1e-7
        assert ev.values[r.name][0] == pytest.approx(ref["values"][r.name], rel=tol), r.name


def test_tornados_chart_only_the_results_an_estimate_moves(small):
    """A chart per moved result (with a bar per end of each estimate shown), the others named
    with the reason; at most ``per_figure`` charts per figure."""
    import matplotlib.pyplot as plt

    from nutrunner_lib.display.plotting import tornados

    oat = small.oat
    figures, left = tornados(oat, per_figure=4)
    try:
        charted = [ax.get_title() for fig in figures for ax in fig.axes if ax.axison]
        labels = {r.label: r for r in sens.RESULTS}
        assert set(charted) | {r.label for r, _ in left} == set(labels)
        assert not set(charted) & {r.label for r, _ in left}
        for r, why in left:
            assert why == "no estimate moves it"
            assert all(np.isnan(e) or abs(e) <= sens.NEGLIGIBLE for _, e in oat.ranking(r.name))
        for fig in figures:
            assert sum(ax.axison for ax in fig.axes) <= 4
            for ax in (a for a in fig.axes if a.axison):
                moved = [k for k, e in oat.ranking(labels[ax.get_title()].name)
                         if not np.isnan(e) and abs(e) > sens.NEGLIGIBLE]
                assert 0 < len(ax.patches) <= 2 * min(len(moved), 6)
        assert len(figures) == -(-len(charted) // 4)
        assert left and charted             # the real data have both kinds
    finally:
        for fig in figures:
            plt.close(fig)


def test_an_estimate_that_moves_no_number_but_decides_a_conclusion_is_named_so(small):
    """The stage ratio's practical limit enters no headline result, but its low end flips
    the conclusion that the chosen ratio is practical: the findings say so where they list
    the estimates that move nothing."""
    assert any(name == "stage_ratio_practical" for name, _, _ in
               small.oat.flips("gear.n_stage_max"))
    quiet = next(line for line in sens.findings(small) if "move no headline result" in line)
    assert "gear.n_stage_max" in quiet.split(": ", 1)[1].split(";")[0]
    assert "; yet gear.n_stage_max flips a conclusion within its range (below)." in quiet


def test_a_saturating_draw_takes_the_scalar_route_with_the_exact_energy(P):
    """A design whose clamping saturates on its ramp (the batch route has no saturated mode)
    is evaluated by the scalar routes, the held run's energy on the exact route: its results
    are those of the notebooks' solver route, the energy to 1e-7. (With the held run on the
    solver, such a draw took about a second, and a Monte Carlo of them ran past the notebook's
    cell timeout.)"""
    Q = variant(P, {"task10.k_p": 0.00314, "task10.k_i": 2966.0, "task07.t_acc": 0.0031})
    ev = sens.evaluate([Q])
    assert ev.route[0] == "scalar"
    # the held run's energy is the exact route's (not the solver's, which took ~1 s a draw)
    exact_E = tg.held_clamp_run(Q, method="exact", electrical_energy=True).result.info["E_el"]
    assert ev.values["E_tightening"][0] == exact_E
    solver = sens.headline(Q)["values"]
    assert ev.values["E_tightening"][0] == pytest.approx(solver["E_tightening"], rel=1e-7)
    assert ev.values["tool_angle_max"][0] == pytest.approx(solver["tool_angle_max"], rel=1e-6)
    assert abs(ev.values["n_tightenings"][0] - solver["n_tightenings"]) <= 1


def test_the_spread_table_prints_the_count_of_tightenings_in_whole_ones(P, small):
    """The study's nominal count is task 12's key result to the tightening (floored, as a
    charge holds whole ones), not 4 significant digits (10370 for 10367)."""
    from nutrunner_lib.display.tables import spread_table
    from nutrunner_lib.studies import results
    row = next(r for r in spread_table(small).rows if r[0] == "n_tightenings")
    key = results.compute(P, studies=False)["results"]["task12.n_tightenings"]
    assert row[2] == f"{key:.0f}" and float(row[2]) == np.floor(small.oat.nominal.values[
        "n_tightenings"][0])
    assert all(cell.isdigit() for cell in row[3:6])                 # mean, 5 %, 95 %: whole
