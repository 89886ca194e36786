"""The workflow's pre-flight check builds every terrain a study and its sweep name before any job."""

from __future__ import annotations

import copy

import pytest

from riverstudy.config import load_config
from riverstudy.study.preflight import check_terrains
from riverstudy.terrain.from_config import terrain_from_config


@pytest.fixture(scope="module")
def quick(repo_root):
    return load_config(repo_root / "workflows" / "config" / "quick.yaml")


def test_the_shipped_study_and_its_sweep_points_pass(quick, repo_root):
    import pandas as pd

    for table in ("quick", "stability"):
        points = pd.read_csv(repo_root / "workflows" / "config" / "sweeps" / f"{table}.tsv", sep="\t")
        check_terrains(quick, points.to_dict("records"), f"{table}.tsv")


def test_a_sweep_point_whose_channel_leaves_the_domain_is_named_before_any_job(quick):
    points = [{"deformation": "bendback", "strength": 1.0}, {"deformation": "bendback", "strength": 1.5}]
    with pytest.raises(ValueError, match=r"sweep\.tsv, row 2 \(deformation bendback, strength 1\.5\): "
                                         r"terrain: the channel's banks reach"):
        check_terrains(quick, points, "sweep.tsv")
    # the same refusal the terrain stage gives when its job runs: the check builds the same terrain
    config = copy.deepcopy(quick)
    config["deformations"]["bendback"]["strength"] = 1.5
    with pytest.raises(ValueError, match="the channel's banks reach"):
        terrain_from_config(config, "bendback")
    with pytest.raises(ValueError, match=r"deformation 'bendback' \(strength 1\.5\)"):
        check_terrains(config)


def test_rows_that_do_not_sweep_the_strength_are_not_built(quick):
    check_terrains(quick, [{"target_radius": 0.02, "strength": float("nan")}, {"groups": 8}])
