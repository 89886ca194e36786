"""The write-up's findings: Pareto fronts, the cheapest and closest result, who beats low-res."""

from __future__ import annotations


import numpy as np
import pandas as pd
import pytest

from riverstudy.report.findings import ERRORS, terrain_findings


def _summary(rows, terrain="bend"):
    """Summary rows (name, wall time, chamfer x floor, width x floor) plus the noise floor."""
    table = pd.DataFrame([{"terrain": terrain, "label": f"{terrain}/{name}", "is_noise_floor": False,
                           "wall_time_s": cost, "chamfer_x_floor": chamfer, "width_ratio_mad_x_floor": width,
                           "compression_mean": 0.01, "speedup": 100.0 / cost, "truth_wall_time_s": 100.0}
                          for name, cost, chamfer, width in rows])
    floor = pd.DataFrame([{"terrain": terrain, "label": f"{terrain}/noise floor", "is_noise_floor": True,
                           "wall_time_s": np.nan, "chamfer_x_floor": 1.0, "width_ratio_mad_x_floor": 1.0,
                           "compression_mean": 0.0005}])
    return pd.concat([table, floor], ignore_index=True)


ROWS = [("A", 4.0, 3.0, 9.0), ("B", 10.0, 2.0, 8.0), ("low-res", 6.0, 2.5, 2.0), ("medium-res", 9.0, 1.5, 1.5)]


def _brute_force_front(rows, column_index):
    """Names no other row beats in cost and this error (at most as bad in both, better in one)."""
    front = []
    for name, *values in rows:
        cost, error = values[0], values[column_index]
        dominated = any(other[1] <= cost and other[1 + column_index] <= error
                        and (other[1] < cost or other[1 + column_index] < error) for other in rows)
        if not dominated:
            front.append((cost, name))
    return [name for _, name in sorted(front)]


def test_fronts_cheapest_and_closest():
    facts = terrain_findings(_summary(ROWS), "bend")
    assert facts["fronts"]["chamfer_x_floor"] == ["A", "low-res", "medium-res"]
    assert facts["fronts"]["width_ratio_mad_x_floor"] == ["A", "low-res", "medium-res"]
    assert facts["cheapest"]["name"] == "A" and facts["closest"]["name"] == "medium-res"
    assert facts["floor"]["compression_mean"] == pytest.approx(0.0005)
    assert [row["name"] for row in facts["labels"]] == ["A", "B", "low-res", "medium-res"]


def test_no_method_beats_low_res_unless_cheaper_and_better_in_every_error():
    assert terrain_findings(_summary(ROWS), "bend")["methods_beating_low_res"] == []
    # A becomes better than low-res in both errors at a lower cost: it beats it; B better but dearer: not
    rows = [("A", 4.0, 2.0, 1.9), ("B", 10.0, 1.0, 1.0), ("low-res", 6.0, 2.5, 2.0)]
    assert terrain_findings(_summary(rows), "bend")["methods_beating_low_res"] == ["A"]
    # better in one error only: no
    rows = [("A", 4.0, 2.0, 2.1), ("low-res", 6.0, 2.5, 2.0)]
    assert terrain_findings(_summary(rows), "bend")["methods_beating_low_res"] == []


def test_fronts_match_brute_force_on_random_summaries():
    rng = np.random.default_rng(3)
    for _ in range(50):
        names = ["A", "B", "B-flow", "A+", "low-res", "medium-res"]
        rows = [(name, *np.round(rng.uniform(1, 5, 3), 1)) for name in names]
        facts = terrain_findings(_summary(rows), "bend")
        for index, column in enumerate(ERRORS, start=1):
            assert sorted(facts["fronts"][column]) == sorted(_brute_force_front(rows, index)), rows


def test_terrains_are_kept_apart_and_an_unknown_one_is_an_error():
    both = pd.concat([_summary(ROWS, "bend"), _summary([("A", 1.0, 9.0, 9.0)], "wide")], ignore_index=True)
    assert terrain_findings(both, "wide")["cheapest"]["name"] == "A"
    assert terrain_findings(both, "bend")["cheapest"]["wall_time_s"] == 4.0
    with pytest.raises(KeyError, match="nothing on terrain 'flat'"):
        terrain_findings(both, "flat")


def test_method_c_is_set_against_its_own_target_with_the_reasons_it_quotes():
    rows = [("A", 3.0, 1.5, 8.0), ("C", 26.0, 1.4, 5.0), ("low-res", 2.0, 1.9, 2.0)]
    summary = _summary(rows)
    summary["volume_profile_error_x_floor"] = [9.0, 6.0, 4.0, 1.0]
    carried = terrain_findings(summary, "bend")["carried"]
    assert not carried["beats"]
    assert carried["cost_ratio"] == pytest.approx(13.0)
    assert (carried["target_s"], carried["own_s"]) == pytest.approx((2.0, 24.0))  # C's cost includes its target's
    assert carried["better"] == {"Chamfer distance": (1.4, 1.9)}
    assert carried["worse"] == {"width error": (5.0, 2.0)}
    assert carried["placement"] == (6.0, 4.0)
    assert carried["width_between"] == (8.0, 5.0, 2.0)  # between A's and the target's
    # cheaper and better in both: C beats its target, and a width outside A..target is not 'between'
    rows = [("A", 3.0, 1.5, 8.0), ("C", 1.5, 1.4, 1.0), ("low-res", 2.0, 1.9, 2.0)]
    carried = terrain_findings(_summary(rows), "bend")["carried"]
    assert carried["beats"] and carried["worse"] == {} and carried["width_between"] is None
    assert carried["placement"] is None  # the summary has no placement column
    assert terrain_findings(_summary(ROWS), "bend")["carried"] is None  # no C in the study


def test_onset_counts_tell_bracketed_onsets_from_those_that_come_and_go_or_sit_at_an_end():
    from riverstudy.report.findings import onset_counts
    from riverstudy.viz.sweep_plot import breakdown_brackets

    strengths = [0.0, 0.1, 0.2, 0.3, 0.5]
    broken = {"held": [0, 0, 0, 0, 0], "clean": [0, 0, 1, 1, 1], "flicker": [0, 0, 1, 0, 1],
              "early": [0, 1, 1, 1, 1], "late": [0, 0, 0, 0, 1], "unchanged": [1, 1, 1, 1, 1]}
    points = pd.DataFrame([{"terrain": "bend", "method": method, "error_name": "chamfer_x_floor", "strength": s,
                            "broken": bool(b)} for method, flags in broken.items() for s, b in zip(strengths, flags)])
    counts = onset_counts(breakdown_brackets(points))
    assert counts == {"cells": 6, "holding": 1, "unchanged": 1, "onsets": 4, "bracketed": 1, "come_and_go": 1,
                      "few_below": 1, "few_above": 1}
