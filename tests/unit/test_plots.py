"""The Pareto front against brute force."""

from __future__ import annotations

import numpy as np

from riverstudy.metrics.pareto import pareto_front


def _brute_force(cost, error):
    front = []
    for i in range(len(cost)):
        if not (np.isfinite(cost[i]) and np.isfinite(error[i])):
            continue
        dominated = any(
            cost[j] <= cost[i] and error[j] <= error[i] and (cost[j] < cost[i] or error[j] < error[i])
            for j in range(len(cost))
            if j != i and np.isfinite(error[j]) and np.isfinite(cost[j])
        )
        if not dominated:
            front.append(i)
    return sorted(front)


def test_pareto_front_matches_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(50):
        n = rng.integers(1, 30)
        cost = rng.integers(1, 10, n).astype(float)  # ties on purpose
        error = rng.integers(1, 10, n).astype(float)
        error[rng.random(n) < 0.1] = np.nan
        assert sorted(pareto_front(cost, error).tolist()) == _brute_force(cost, error)


def test_pareto_front_is_sorted_by_cost_with_falling_error():
    cost = np.array([5.0, 1.0, 3.0, 10.0])
    error = np.array([2.0, 9.0, 4.0, 1.0])
    front = pareto_front(cost, error)
    assert front.tolist() == [1, 2, 0, 3]
