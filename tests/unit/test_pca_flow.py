"""Variant B-flow: grouping by channel arc length on a river that bends back toward its emitter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from riverstudy.config import load_config
from riverstudy.deform.pca.method import FitOptions, fit_transforms, group_indices, set_statistics
from riverstudy.deform.pca.sequence import Correspondence
from riverstudy.terrain.from_config import terrain_from_config

CONFIG = Path(__file__).resolve().parents[2] / "workflows" / "config" / "bendback.yaml"
GROUPS = 12


@pytest.fixture(scope="module")
def terrains():
    config = load_config(CONFIG)
    return terrain_from_config(config, "base"), terrain_from_config(config, "bendback")


def emitter_distance_along_centerline(terrain):
    s = np.linspace(terrain.emitter.s, terrain.outlet_s, 3000)
    x, y = terrain.from_channel(s, np.zeros_like(s))
    return np.hypot(x - terrain.emitter.center[0], y - terrain.emitter.center[1])


def channel_water(terrain, rng, count, s=None, n_fraction=None, lift=None):
    """Particles filling the channel: s along it, |n| < 0.7 half width, up to 4 cm above the bed."""
    s = rng.uniform(terrain.emitter.s, terrain.outlet_s, count) if s is None else s
    n_fraction = rng.uniform(-0.7, 0.7, count) if n_fraction is None else n_fraction
    lift = rng.uniform(0.0, 0.04, count) if lift is None else lift
    points = terrain.surface_point(s, n_fraction * terrain.halfwidth(s))
    points[:, 2] += lift
    return points, (s, n_fraction, lift)


@pytest.mark.parametrize("config_name", ["bendback.yaml", "quick.yaml"])
def test_bendback_config_heads_back_toward_the_emitter(config_name):
    """The bend-back family of the tests and of the default study's sweeps really bends back."""
    config = load_config(CONFIG.parent / config_name)
    base, deformed = (terrain_from_config(config, name) for name in ("base", "bendback"))
    assert np.all(np.diff(emitter_distance_along_centerline(base)) > 0)  # the reference is clean
    distance = emitter_distance_along_centerline(deformed)
    decreasing = np.diff(distance) < 0
    assert decreasing.mean() > 0.15
    assert (np.maximum.accumulate(distance) - distance).max() > 0.5 * deformed.params["channel_width"]


def test_flow_grouping_is_monotone_in_s_where_straight_line_grouping_is_not(terrains):
    _, deformed = terrains
    rng = np.random.default_rng(30)
    points, (s, _, _) = channel_water(deformed, rng, 20000)
    order = np.argsort(s)
    labels = {}
    for variant in ("standard", "flow"):
        correspondence = Correspondence.for_terrain(variant, deformed)
        q = correspondence.coordinate(points)
        stats = set_statistics(points, q, GROUPS, origin=correspondence.origin)
        labels[variant] = group_indices(q, stats.edges)[order]
    assert np.all(np.diff(labels["flow"]) >= 0)
    # Straight-line groups mix distant reaches: some group holds particles far apart along s.
    assert np.any(np.diff(labels["standard"]) < 0)
    spread = [np.ptp(s[order][labels["standard"] == g]) for g in range(GROUPS)]
    group_length = (deformed.outlet_s - deformed.emitter.s) / GROUPS
    assert max(spread) > 3 * group_length


def test_flow_variant_fits_a_bent_back_target_better(terrains):
    base, deformed = terrains
    rng = np.random.default_rng(31)
    ref, _ = channel_water(base, rng, 30000)
    # The target is the same kind of water on the deformed terrain, sampled coarser; the
    # "ideal" deformed reference puts each particle at its channel coordinates on T1.
    tgt, _ = channel_water(deformed, rng, 6000)
    s0, n0 = base.to_channel(ref[:, 0], ref[:, 1])
    lift = ref[:, 2] - base.height(ref[:, 0], ref[:, 1])
    s1 = s0 * deformed.length / base.length
    ideal, _ = channel_water(deformed, rng, len(ref), s=s1, n_fraction=n0 / base.halfwidth(s0), lift=lift)
    options = FitOptions(min_std=1e-4)
    errors = {}
    for variant in ("standard", "flow"):
        ref_corr, tgt_corr = Correspondence.for_terrain(variant, base), Correspondence.for_terrain(variant, deformed)
        ref_q, tgt_q = ref_corr.coordinate(ref), tgt_corr.coordinate(tgt)
        fit = fit_transforms(
            set_statistics(ref, ref_q, GROUPS, origin=ref_corr.origin),
            set_statistics(tgt, tgt_q, GROUPS, origin=tgt_corr.origin),
            options,
            ref_corr.frame_terrain,
            tgt_corr.frame_terrain,
        )
        moved, _ = fit.apply(ref, ref_q)
        assert np.isfinite(moved).all()
        errors[variant] = (np.linalg.norm(moved - ideal, axis=1).mean(), cKDTree(tgt).query(moved)[0].mean())
    noise_floor = cKDTree(tgt).query(ideal)[0].mean()  # the ideal result against this coarse target
    half_width = deformed.params["channel_width"] / 2
    per_particle, to_target = errors["flow"]
    assert per_particle < 0.5 * half_width and to_target < 1.3 * noise_floor
    assert errors["standard"][0] > 5 * per_particle and errors["standard"][1] > 2 * to_target
