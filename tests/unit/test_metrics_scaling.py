"""The cost model: fixed cost + a·N^b recovered from synthetic timings, projections, crossovers, refusals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from riverstudy.metrics.scaling import IllPosedFit, crossover, fit_power_law, project

COUNTS = np.repeat(np.logspace(3, 5, 6), 3)  # 6 levels, 3 repeats each (like reference + 2 seeds)


def timings(fixed, scale, exponent, noise, seed=0, counts=COUNTS):
    rng = np.random.default_rng(seed)
    return (fixed + scale * counts ** exponent) * np.exp(rng.normal(0.0, noise, len(counts)))


def test_the_fit_recovers_a_known_exponent_and_fixed_cost_from_noisy_timings():
    fixed, scale, exponent = 1.5, 2e-5, 1.33
    fit = fit_power_law(COUNTS, timings(fixed, scale, exponent, noise=0.03))
    assert abs(fit.exponent - exponent) < 3 * fit.exponent_error + 1e-3
    assert abs(fit.exponent - exponent) < 0.1
    assert abs(fit.fixed - fixed) < 0.25 * fixed
    assert 0 < fit.exponent_error < 0.1
    assert fit.points == len(COUNTS) and fit.distinct_counts == 6
    assert fit.relative_rms == pytest.approx(0.03, rel=0.6)


def test_noise_free_timings_give_the_exact_law_and_a_vanishing_uncertainty():
    fit = fit_power_law(COUNTS, timings(0.8, 3e-4, 1.0, noise=0.0))
    assert fit.exponent == pytest.approx(1.0, abs=1e-6)
    assert fit.fixed == pytest.approx(0.8, rel=1e-5)
    assert fit.scale == pytest.approx(3e-4, rel=1e-5)
    assert fit.exponent_error < 1e-6
    assert fit.predict(1e6) == pytest.approx(0.8 + 3e-4 * 1e6, rel=1e-5)


def test_the_exponent_error_covers_the_truth_in_most_noisy_repeats():
    """The ±1σ of b holds the true exponent in about 68 % of noise draws (checked loosely, 40-95 %)."""
    inside = 0
    for seed in range(40):
        fit = fit_power_law(COUNTS, timings(1.0, 1e-4, 1.2, noise=0.05, seed=seed))
        inside += abs(fit.exponent - 1.2) <= fit.exponent_error
    assert 0.4 <= inside / 40 <= 0.95


def test_projection_is_flagged_as_extrapolated_beyond_the_data_and_brackets_the_truth():
    fit = fit_power_law(COUNTS, timings(1.5, 2e-5, 1.33, noise=0.03))
    inside, beyond = project(fit, 5e4, 400, seed=1), project(fit, 1e7, 400, seed=1)
    assert not inside.extrapolated and beyond.extrapolated
    truth = 1.5 + 2e-5 * 1e7 ** 1.33
    assert beyond.low < beyond.value < beyond.high
    assert beyond.low / 2 < truth < beyond.high * 2  # loose: the interval is 1 σ, the data end 100× lower
    assert (inside.high - inside.low) / inside.value < (beyond.high - beyond.low) / beyond.value


def test_crossover_matches_a_brute_force_root_of_the_true_speed_up():
    resim = dict(fixed=2.0, scale=1e-4, exponent=1.33)
    method = dict(fixed=1.0, scale=2e-4, exponent=1.0)
    fit_resim = fit_power_law(COUNTS, timings(**resim, noise=0.0))
    fit_method = fit_power_law(COUNTS, timings(**method, noise=0.0))

    def speedup(n):
        return (resim["fixed"] + resim["scale"] * n ** resim["exponent"]) / (
            method["fixed"] + method["scale"] * n ** method["exponent"])

    for target in (3.0, 40.0):
        expected = brentq(lambda log_n: speedup(np.exp(log_n)) - target, np.log(10.0), np.log(1e12))
        found = crossover(fit_resim, fit_method, target, 200, seed=3)
        assert found.value == pytest.approx(np.exp(expected), rel=0.01)
        assert found.reached == 1.0
    assert not crossover(fit_resim, fit_method, 3.0, 200, seed=3).extrapolated  # within N = 1e3 ... 1e5
    assert crossover(fit_resim, fit_method, 40.0, 200, seed=3).extrapolated  # beyond N = 1e5
    assert crossover(fit_resim, fit_method, 2.0, 200, seed=3).extrapolated  # below N = 1e3


def test_a_speed_up_that_never_reaches_the_target_gives_no_crossover():
    same = fit_power_law(COUNTS, timings(1.0, 1e-4, 1.0, noise=0.0))
    found = crossover(same, same, 2.0, 100, seed=0)
    assert np.isnan(found.value) and found.extrapolated and found.reached == 0.0
    assert np.isnan(found.low) and np.isnan(found.high)


@pytest.mark.parametrize("counts, values, reason", [
    ([1e3, 1e3, 1e4, 1e4, 1e4], [1, 1.1, 5, 5.2, 5.1], "at 2"),  # two distinct N cannot fix three parameters
    ([1e3, 1e4, 1e5], [1, 2, 3], "got 3 at 3"),  # no more points than parameters
    ([1e3, 1e4, 1e5, 1e6], [1, 2, -3, 4], "finite and > 0"),
    ([1e3, 1e4, 0, 1e6], [1, 2, 3, 4], "finite and > 0"),
    ([1e3, 1e4, 1e5, 1e6], [1, 2, float("nan"), 4], "finite and > 0"),
    ([1e3, 1e4, 1e5], [1, 2, 3, 4], "3 particle counts but 4"),
    # two levels of three runs each, the runs of a level a few particles apart: still two counts
    ([1156, 1160, 1171, 2093, 2095, 2110], [6.8, 7.0, 6.9, 16.4, 16.0, 17.1], "got 6 at 2"),
    # falling with N: no fixed cost + a·N^b with b >= 0 describes it
    ([1e3, 1e4, 1e5, 1e6, 1e7], [50, 20, 9, 3.5, 1.2], "ends on its lower bound"),
    # a fixed cost with noise: b goes to 0, the N-dependent part is a second fixed cost
    ([1e3, 1e3, 1e4, 1e4, 1e5, 1e5], [5.0, 5.1, 4.9, 5.05, 5.02, 4.95], "ends on its lower bound"),
    # a fixed cost with a trace of work: 0.2 % of the cost at the largest N, far below any timing's noise
    ([1e2, 1e3, 3e3, 1e4], [5 + 1e-6 * 1e2, 5 + 1e-6 * 1e3, 5 + 1e-6 * 3e3, 5 + 1e-6 * 1e4], "not grow measurably"),
])
def test_ill_posed_input_is_refused_with_the_reason(counts, values, reason):
    with pytest.raises(IllPosedFit, match="wall time") as err:
        fit_power_law(counts, values, what="wall time")
    assert reason in str(err.value)


def test_a_noisy_crossover_has_an_interval_around_the_true_one():
    resim, method = (2.0, 1e-4, 1.33), (1.0, 2e-4, 1.0)
    fit_resim = fit_power_law(COUNTS, timings(*resim, noise=0.04, seed=5))
    fit_method = fit_power_law(COUNTS, timings(*method, noise=0.04, seed=6))
    found = crossover(fit_resim, fit_method, 10.0, 300, seed=2)
    true = np.exp(brentq(lambda x: (resim[0] + resim[1] * np.exp(x) ** resim[2])
                         / (method[0] + method[1] * np.exp(x) ** method[2]) - 10.0, np.log(10.0), np.log(1e12)))
    assert found.low < found.value < found.high
    assert found.low / 1.5 < true < found.high * 1.5
    assert found.reached > 0.9


def test_draws_that_never_reach_the_target_widen_the_interval_upward_not_shift_it():
    """A target near the largest speed-up the noisy fits allow: part of the draws never reach it. They
    count as crossing at N = infinity, so the interval still holds the central estimate (counting
    only the draws that reach it put both ends above it) and its upper end is infinite."""
    resim, method = (2.0, 1e-4, 1.33), (1.0, 2e-4, 1.0)
    fit_resim = fit_power_law(COUNTS, timings(*resim, noise=0.3, seed=5))
    fit_method = fit_power_law(COUNTS, timings(*method, noise=0.3, seed=6))
    found = crossover(fit_resim, fit_method, 20.0, 400, seed=2)
    assert 0.5 < found.reached < 0.84, found
    assert found.low <= found.value and found.high == np.inf


def test_observed_order_recovers_a_known_convergence_rate():
    from riverstudy.metrics.scaling import observed_order

    radius = np.array([0.0075, 0.005, 0.00375, 0.0025])
    exact = observed_order(radius, 3.0 * radius ** 1.5)
    assert exact.order == pytest.approx(1.5) and exact.error < 1e-9 and exact.points == 4
    noisy = observed_order(radius, 3.0 * radius ** 1.5 * np.exp(np.random.default_rng(1).normal(0, 0.05, 4)))
    assert abs(noisy.order - 1.5) < 3 * noisy.error + 0.05 and 0 < noisy.error < 0.5
    three = observed_order(radius[:3], 2.0 * radius[:3] ** 2 * np.array([1.0, 1.1, 0.95]))
    assert np.isfinite(three.error) and three.error > 0
    two = observed_order(radius[:2], 2.0 * radius[:2] ** 2)
    assert two.order == pytest.approx(2.0) and np.isnan(two.error)
    with pytest.raises(IllPosedFit, match="two or more radii"):
        observed_order([0.005, 0.0025], [0.1, 0.0], what="1 - IoU")  # a zero difference has no logarithm


def test_a_cost_that_does_not_grow_is_a_constant_and_its_crossover_is_the_re_simulation_s():
    """A method whose cost stays at its fixed cost over the measured counts (method A's start-up
    dominated timings): ``fit_cost`` models it as its mean, and the crossover is where the
    re-simulation's fit reaches target × that mean (a brute-force root), flagged extrapolated
    beyond the data."""
    from riverstudy.metrics.scaling import ConstantFit, NoGrowth, fit_cost

    flat = [4.0, 4.1, 3.9, 4.05, 4.0, 3.95]
    counts = [1e3, 1e3, 1e4, 1e4, 1e5, 1e5]
    with pytest.raises(NoGrowth):
        fit_power_law(counts, flat)
    constant = fit_cost(counts, flat)
    assert isinstance(constant, ConstantFit) and constant.fixed == pytest.approx(np.mean(flat))
    assert np.allclose(constant.predict([10.0, 1e9]), np.mean(flat))
    resim = (2.0, 1e-4, 1.33)
    fit_resim = fit_cost(COUNTS, timings(*resim, noise=0.0))
    assert fit_resim.model == "power law"
    target = 400.0  # reached beyond the counts the re-simulation was measured at (1e3 ... 1e5)
    expected = np.exp(brentq(lambda x: resim[0] + resim[1] * np.exp(x) ** resim[2] - target * np.mean(flat),
                             np.log(10.0), np.log(1e12)))
    found = crossover(fit_resim, constant, target, 300, seed=4)
    assert found.value == pytest.approx(expected, rel=0.01) and found.extrapolated
    assert found.low < found.value < found.high
    # a b the data leave open (error above MAX_EXPONENT_ERROR) is no growth either
    noisy = fit_cost([1e3, 2e3, 4e3, 8e3, 1.6e4], [7.0, 8.5, 6.9, 9.4, 7.8])
    assert noisy.model == "constant"


def test_a_fit_with_its_fixed_cost_on_the_bound_projects_an_interval_that_holds_its_own_estimate():
    """Costs that barely grow, measured under noise (method A's in the scaling study: 1.9-3.9 s over
    5 levels): the fit puts the fixed cost on its bound 0, where its covariance (0 ± 8 s) said nothing;
    sampled from it, with the fixed costs clipped at 0, every draw shifted up and the ±1σ interval lay
    above the estimate (5.6 s within 6.7-64 s at 2.5 mm)."""
    counts = np.array([2680.0, 5872.0, 12109.0, 21735.0, 48205.0])
    wall = np.array([1.89, 3.00, 3.37, 3.43, 3.93])
    fit = fit_power_law(counts, wall)
    assert fit.fixed == 0.0 and fit.fixed_error == 0.0  # on its bound, held there: a·N^b alone
    for n in (counts.max(), 164845.0, 1e6):
        estimate = project(fit, n, 2000, seed=3)
        assert estimate.low <= estimate.value <= estimate.high
        assert estimate.low >= 0.0
