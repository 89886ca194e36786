"""Comparison of streamed sequences and the two CLIs, on synthetic slabs over the tiny terrain."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from riverstudy.cli import main
from riverstudy.config import load_config
from riverstudy.io.particles import ParticleFileError, ParticleSequenceReader, ParticleSequenceWriter
from riverstudy.metrics.compare import COMPARISON_COLUMNS, METRICS, PROFILE_COLUMNS, MetricSettings, compare_sequences
from riverstudy.metrics.shape import rest_spacing
from riverstudy.metrics.synthetic import channel_slab
from riverstudy.io.tables import read_table
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import save_terrain

CONFIG_PATH = "workflows/config/tiny.yaml"
FRAMES = 3


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    config = load_config(CONFIG_PATH)
    terrain = terrain_from_config(config, "bend")
    folder = tmp_path_factory.mktemp("metrics")
    terrain_path = folder / "bend.h5"
    save_terrain(terrain, terrain_path, config=config, seed=1, name="bend")
    return config, terrain, folder, terrain_path


def _write(path, frames, radius, frame_rate=20.0, t0=0.2):
    with ParticleSequenceWriter(path, {}, radius, frame_rate) as writer:
        for index, positions in enumerate(frames):
            count = len(positions)
            writer.write_frame(t0 + index / frame_rate, positions, np.zeros((count, 3)), np.full(count, 1000.0),
                               np.arange(count))
    return path


def _slab(terrain, radius, slab_width=0.16, shift=(0.0, 0.0, 0.0), depth=0.04, lattice="xy"):
    s_range = (terrain.emitter.s, terrain.outlet_s)
    return channel_slab(terrain, radius, slab_width, depth, s_range, lattice=lattice) + np.asarray(shift)


def _values(table, metric, unit, frame=None):
    rows = table[(table.metric == metric) & (table.unit == unit)]
    if frame is not None:
        rows = rows[rows.frame == frame]
    return rows.value.to_numpy()


def test_identical_and_shifted_sequences(setup):
    config, terrain, folder, _ = setup
    radius = config["simulation"]["resolutions"]["high"]
    settings = MetricSettings.from_config(config)
    truth_path = _write(folder / "truth.h5", [_slab(terrain, radius)] * FRAMES, radius)
    shift = (0.0, 0.0, 0.3 * radius)
    shifted_path = _write(folder / "shifted.h5", [_slab(terrain, radius, shift=shift)] * FRAMES, radius)
    with ParticleSequenceReader(truth_path) as truth, ParticleSequenceReader(truth_path) as same:
        result = compare_sequences(same, truth, terrain, settings, "same", "bend")
    table = result.table
    assert list(table.columns) == COMPARISON_COLUMNS
    assert set(table.metric) <= set(METRICS)
    np.testing.assert_allclose(_values(table, "chamfer", "m"), 0.0)
    np.testing.assert_allclose(_values(table, "iou", "1"), 1.0)
    np.testing.assert_allclose(_values(table, "iou_time_averaged", "1"), 1.0)
    np.testing.assert_allclose(_values(table, "width_ratio_mad", "1"), 0.0, atol=1e-12)
    assert len(_values(table, "chamfer", "m")) == FRAMES
    with ParticleSequenceReader(shifted_path) as shifted, ParticleSequenceReader(truth_path) as truth:
        table = compare_sequences(shifted, truth, terrain, settings, "shifted", "bend").table
    d = 0.3 * radius
    np.testing.assert_allclose(_values(table, "chamfer", "m"), d, rtol=1e-6)
    np.testing.assert_allclose(_values(table, "chamfer", "spacing"), d / (2 * radius), rtol=1e-6)
    # a vertical shift leaves the width alone
    np.testing.assert_allclose(_values(table, "width_ratio_mad", "1"), 0.0, atol=1e-9)


def test_low_res_of_the_same_water_scores_like_the_truth(setup):
    config, terrain, folder, _ = setup
    high, low = config["simulation"]["resolutions"]["high"], config["simulation"]["resolutions"]["low"]
    settings = MetricSettings.from_config(config)
    # Rows along the channel in whole low-res cells, so both radii tile exactly the same slab. Its
    # depth is two low-res layers: the occupancy does not resolve water thinner than about half the
    # deposit reach 4r.
    cell = rest_spacing(low)
    slab = dict(slab_width=5 * cell, depth=2 * cell, lattice="channel")
    truth_path = _write(folder / "truth_hr.h5", [_slab(terrain, high, **slab)] * FRAMES, high)
    low_path = _write(folder / "low.h5", [_slab(terrain, low, **slab)] * FRAMES, low)
    narrow = dict(slab, slab_width=4 * cell)
    narrow_path = _write(folder / "narrow.h5", [_slab(terrain, high, **narrow)] * FRAMES, high)
    with ParticleSequenceReader(low_path) as cand, ParticleSequenceReader(truth_path) as truth:
        result = compare_sequences(cand, truth, terrain, settings, "low", "bend")
    assert _values(result.table, "iou", "1").min() > 0.95
    assert _values(result.table, "width_ratio_mad", "1", frame=-1)[0] < 0.02
    assert _values(result.table, "depth_ratio_mad", "1", frame=-1)[0] < 0.02
    assert _values(result.table, "occupancy_support_radius", "m")[0] == pytest.approx(4 * low)
    with ParticleSequenceReader(narrow_path) as cand, ParticleSequenceReader(truth_path) as truth:
        result = compare_sequences(cand, truth, terrain, settings, "narrow", "bend")
    assert _values(result.table, "width_ratio_mad", "1", frame=-1)[0] == pytest.approx(0.2, abs=1e-3)
    profile = result.profile
    assert list(profile.columns) == PROFILE_COLUMNS
    ratio = profile[profile.metric == "width_ratio"]
    assert len(ratio) == config["metrics"]["s_bins"]
    np.testing.assert_allclose(ratio.value, 0.8, atol=1e-3)
    assert (profile[profile.metric == "frames"].value == FRAMES).all()


def test_empty_frames_and_bad_pairs(setup):
    config, terrain, folder, _ = setup
    radius = config["simulation"]["resolutions"]["high"]
    settings = MetricSettings.from_config(config)
    slab = _slab(terrain, radius, depth=0.08)
    none = np.zeros((0, 3))
    truth_path = _write(folder / "truth_e.h5", [slab] * FRAMES, radius)
    holey_path = _write(folder / "holey.h5", [slab, none, slab], radius)
    rare_path = _write(folder / "rare.h5", [none, none, slab], radius)
    with ParticleSequenceReader(holey_path) as cand, ParticleSequenceReader(truth_path) as truth:
        table = compare_sequences(cand, truth, terrain, settings, "holey", "bend").table
    assert list(_values(table, "empty_frame", "flag")) == [0.0, 1.0, 0.0]
    chamfer = _values(table, "chamfer", "m")
    assert math.isnan(chamfer[1]) and chamfer[0] == 0.0
    assert math.isnan(_values(table, "iou", "1")[1])
    assert _values(table, "empty_frames", "count")[0] == 1
    # water present in 2 of 3 frames stays in the mean shape (eroded at its surface) ...
    assert 0.6 < _values(table, "iou_time_averaged", "1")[0] < 1.0
    # ... water present in 1 of 3 frames does not
    with ParticleSequenceReader(rare_path) as cand, ParticleSequenceReader(truth_path) as truth:
        table = compare_sequences(cand, truth, terrain, settings, "rare", "bend").table
    assert _values(table, "iou_time_averaged", "1")[0] == 0.0

    empty_path = _write(folder / "empty.h5", [np.zeros((0, 3))] * FRAMES, radius)
    short_path = _write(folder / "short.h5", [slab] * (FRAMES - 1), radius)
    late_path = _write(folder / "late.h5", [slab] * FRAMES, radius, t0=0.5)
    with ParticleSequenceReader(empty_path) as cand, ParticleSequenceReader(truth_path) as truth:
        with pytest.raises(ValueError, match="every frame .* is empty"):
            compare_sequences(cand, truth, terrain, settings, "empty", "bend")
    with ParticleSequenceReader(short_path) as cand, ParticleSequenceReader(truth_path) as truth:
        with pytest.raises(ParticleFileError, match="frames"):
            compare_sequences(cand, truth, terrain, settings, "short", "bend")
    with ParticleSequenceReader(late_path) as cand, ParticleSequenceReader(truth_path) as truth:
        with pytest.raises(ValueError, match="not paired"):
            compare_sequences(cand, truth, terrain, settings, "late", "bend")


def test_spacing_unit_is_the_truth_files_radius(setup):
    """The unit of "spacing" rows is 2 r of the truth as its file records it, not the config's."""
    config, terrain, folder, _ = setup
    settings = MetricSettings.from_config(config)
    radius = 1.25 * config["simulation"]["resolutions"]["high"]  # a truth the config does not describe
    coarse = 2 * radius
    truth_path = _write(folder / "truth_r.h5", [_slab(terrain, radius)] * FRAMES, radius)
    shifted_path = _write(folder / "shifted_r.h5", [_slab(terrain, coarse, shift=(0.0, 0.0, 0.01))] * FRAMES, coarse)
    with ParticleSequenceReader(shifted_path) as cand, ParticleSequenceReader(truth_path) as truth:
        result = compare_sequences(cand, truth, terrain, settings, "coarse", "bend")
    assert result.spacing == 2 * radius
    np.testing.assert_allclose(_values(result.table, "chamfer", "spacing"),
                               _values(result.table, "chamfer", "m") / (2 * radius))
    # a candidate finer than the truth: the files were swapped
    with ParticleSequenceReader(truth_path) as cand, ParticleSequenceReader(shifted_path) as truth:
        with pytest.raises(ValueError, match=f"candidate {truth_path}.* ground truth {shifted_path}.* swapped"):
            compare_sequences(cand, truth, terrain, settings, "swapped", "bend")


def _bench(path, seconds, rss):
    path.write_text("s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"
                    f"{seconds:.2f}\t0:00:00\t{rss}\t1\t1\t1\t0\t0\t0\t0\n")
    return str(path)


def test_cli_metrics_then_summarize(setup, tmp_path):
    config, terrain, folder, terrain_path = setup
    radius = config["simulation"]["resolutions"]["high"]
    truth = _write(tmp_path / "gt1.h5", [_slab(terrain, radius)] * FRAMES, radius)
    truth2 = _write(tmp_path / "gt2.h5", [_slab(terrain, radius, shift=(0.0, 0.0, 0.2 * radius))] * FRAMES, radius)
    method = _write(tmp_path / "b.h5", [_slab(terrain, radius, slab_width=0.12)] * FRAMES, radius)
    diagnostics = tmp_path / "diag.json"
    diagnostics.write_text(json.dumps({"volume_change": {"mean": 0.01, "std": 0.002, "note": "text"}}))
    common = ["--config", CONFIG_PATH, "--truth", str(truth), "--terrain", str(terrain_path)]
    assert main(["metrics", *common, "--candidate", str(method), "--label", "bend/B", "--out",
                 str(tmp_path / "b.csv"), "--method-diagnostics", str(diagnostics)]) == 0
    assert main(["metrics", *common, "--no-density", "--candidate", str(truth2), "--label", "bend/floor", "--out",
                 str(tmp_path / "floor.csv"), "--profile", str(tmp_path / "floor_profile.csv")]) == 0
    text = (tmp_path / "b.csv").read_text()
    assert text.startswith("# ") and "config_sha256" in text
    table = read_table(tmp_path / "b.csv", COMPARISON_COLUMNS)
    assert set(table.terrain) == {"bend"}
    assert _values(table, "volume_change_mean", "1")[0] == pytest.approx(0.01)
    assert "volume_change_note" not in set(table.metric)
    for (metric, unit), _ in table.groupby(["metric", "unit"]):  # every row is documented in METRICS
        key = "volume_change_*" if metric.startswith("volume_change_") else metric
        assert unit in METRICS[key][0], (metric, unit)
    compression = _values(table, "compression_mean", "1")
    assert len(compression) == FRAMES and np.isfinite(compression).all()
    assert (_values(table, "interior_fraction", "1") > 0).all()
    assert (tmp_path / "b_profile.csv").exists() and (tmp_path / "floor_profile.csv").exists()

    benches = [f"target={_bench(tmp_path / 'target.tsv', 30.0, 400)}",
               f"fit={_bench(tmp_path / 'fit.tsv', 4.0, 'NA')}",
               f"gt={_bench(tmp_path / 'gt.tsv', 136.0, 900)}"]
    out = tmp_path / "summary.csv"
    assert main(["summarize", "--config", CONFIG_PATH, "--comparisons", str(tmp_path / "b.csv"),
                 "--noise-floor", str(tmp_path / "floor.csv"), "--benchmarks", *benches,
                 "--cost", "bend/B=target+fit", "bend/floor=gt", "--truth-cost", "bend=gt",
                 "--out", str(out), "--markdown", str(tmp_path / "summary.md"),
                 "--timings", str(tmp_path / "timings.csv")]) == 0
    summary = pd.read_csv(out, comment="#").set_index("label")
    assert list(summary.index) == ["bend/B", "bend/floor"]
    b, floor = summary.loc["bend/B"], summary.loc["bend/floor"]
    assert bool(floor.is_noise_floor) and not bool(b.is_noise_floor)
    assert floor.chamfer_m == pytest.approx(0.2 * radius, rel=1e-6)
    assert b.chamfer_x_floor == pytest.approx(b.chamfer_m / floor.chamfer_m)
    assert floor.chamfer_x_floor == pytest.approx(1.0)
    assert b.width_ratio_mad == pytest.approx(0.25, abs=0.02)
    assert bool(b.breaks_down)
    assert b.speedup == pytest.approx(136.0 / 34.0)
    assert b.max_rss_mb == pytest.approx(400)
    assert b.cost_stages == "target+fit"
    assert floor.speedup == pytest.approx(1.0)
    assert b.volume_change_mean == pytest.approx(0.01)
    assert np.isfinite(b.compression_mean) and np.isnan(floor.compression_mean)  # floor run with --no-density
    assert "bend/B" in (tmp_path / "summary.md").read_text()
    assert len(pd.read_csv(tmp_path / "timings.csv", comment="#")) == 3


def test_cli_errors_write_nothing(setup, tmp_path, capsys):
    config, terrain, folder, terrain_path = setup
    radius = config["simulation"]["resolutions"]["high"]
    truth = _write(tmp_path / "gt.h5", [_slab(terrain, radius)] * FRAMES, radius)
    out = tmp_path / "x.csv"
    base = ["metrics", "--config", CONFIG_PATH, "--truth", str(truth), "--terrain", str(terrain_path),
            "--no-density", "--out", str(out)]
    assert main([*base, "--candidate", str(tmp_path / "missing.h5"), "--label", "x"]) == 2
    assert "missing.h5" in capsys.readouterr().err
    assert main([*base, "--candidate", str(truth), "--label", "bad#label"]) == 2
    assert "bad#label" in capsys.readouterr().err
    assert not out.exists()
    assert main(["summarize", "--config", CONFIG_PATH, "--comparisons", str(tmp_path / "none.csv"),
                 "--out", str(tmp_path / "s.csv")]) == 2
    assert main(["summarize", "--config", CONFIG_PATH, "--comparisons", str(tmp_path / "none.csv"),
                 "--cost", "A=nosuchstage", "--out", str(tmp_path / "s.csv")]) == 2
    assert "nosuchstage" in capsys.readouterr().err
    assert not (tmp_path / "s.csv").exists()


def test_cli_metrics_limits_blas_threads_to_its_own(setup, tmp_path, monkeypatch):
    # OpenBLAS starts a thread per core whatever --threads says; the stage runs its comparison with --threads
    from threadpoolctl import threadpool_info

    from riverstudy.metrics import cli as metrics_cli

    config, terrain, folder, terrain_path = setup
    radius = config["simulation"]["resolutions"]["high"]
    truth = _write(tmp_path / "gt.h5", [_slab(terrain, radius)] * FRAMES, radius)
    seen = []
    original = metrics_cli.compare_sequences

    def recording(*args, **kwargs):
        seen.append([pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"])
        return original(*args, **kwargs)

    monkeypatch.setattr(metrics_cli, "compare_sequences", recording)
    before = [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]
    assert main(["metrics", "--config", CONFIG_PATH, "--threads", "1", "--no-density", "--truth", str(truth),
                 "--terrain", str(terrain_path), "--candidate", str(truth), "--label", "bend/same",
                 "--out", str(tmp_path / "same.csv")]) == 0
    assert seen and seen[0] and all(count == 1 for count in seen[0])
    assert [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"] == before  # restored


def test_no_motion_leaves_out_the_motion_rows_and_keeps_every_other_row(setup, tmp_path):
    # the lean comparison the scaling study runs against the finest truth: what it keeps must be exactly the
    # full comparison's (same deposit, same grid), what it drops exactly motion.METRICS and its profile columns
    from riverstudy.metrics import motion

    config, terrain, folder, terrain_path = setup
    radius = config["simulation"]["resolutions"]["high"]
    rng = np.random.default_rng(3)
    frames = [_slab(terrain, radius) + rng.normal(scale=0.2 * radius, size=(1, 3)) for _ in range(FRAMES)]
    truth = _write(tmp_path / "gt.h5", frames, radius)
    candidate = _write(tmp_path / "c.h5", [_slab(terrain, 1.5 * radius, slab_width=0.12)] * FRAMES, 1.5 * radius)
    common = ["metrics", "--config", CONFIG_PATH, "--threads", "1", "--no-density", "--truth", str(truth),
              "--terrain", str(terrain_path), "--candidate", str(candidate), "--label", "bend/c"]
    assert main([*common, "--out", str(tmp_path / "full.csv")]) == 0
    assert main([*common, "--no-motion", "--out", str(tmp_path / "lean.csv")]) == 0
    full, lean = (read_table(tmp_path / f"{name}.csv", COMPARISON_COLUMNS) for name in ("full", "lean"))
    dropped = set(full.metric) - set(lean.metric)
    assert dropped == set(motion.METRICS) & set(full.metric) and dropped
    assert set(lean.metric) < set(full.metric)
    keys = ["frame", "metric", "unit"]
    kept = full[full.metric.isin(set(lean.metric))].sort_values(keys).reset_index(drop=True)
    pd.testing.assert_frame_equal(lean.sort_values(keys).reset_index(drop=True), kept, check_exact=True)
    assert "motion_metrics: False" in (tmp_path / "lean.csv").read_text()
    profiles = {name: read_table(tmp_path / f"{name}_profile.csv", PROFILE_COLUMNS) for name in ("full", "lean")}
    assert set(profiles["full"].metric) - set(profiles["lean"].metric) == set(motion.PROFILE_METRICS)
    kept = profiles["full"][profiles["full"].metric.isin(set(profiles["lean"].metric))]
    keys = ["s_bin", "metric", "unit"]
    pd.testing.assert_frame_equal(profiles["lean"].sort_values(keys).reset_index(drop=True),
                                  kept.sort_values(keys).reset_index(drop=True), check_exact=True)


def _digest_inputs(setup, tmp_path):
    config, terrain, _, terrain_path = setup
    radius = config["simulation"]["resolutions"]["high"]
    rng = np.random.default_rng(5)
    # frames that differ (the time average must be the digest's, not one frame's), one of them empty
    frames = [_slab(terrain, radius) + rng.normal(scale=0.3 * radius, size=(1, 3)) for _ in range(FRAMES)]
    frames[1] = np.zeros((0, 3))
    truth = _write(tmp_path / "gt.h5", frames, radius)
    candidates = {
        "coarse": _write(tmp_path / "coarse.h5", [_slab(terrain, 1.5 * radius, slab_width=0.12)] * FRAMES, 1.5 * radius),
        "fine": _write(tmp_path / "fine.h5", [_slab(terrain, radius, shift=(0.0, 0.02, 0.0))] * FRAMES, radius),
    }
    return config, terrain_path, truth, candidates


def test_a_truth_digest_gives_every_row_of_the_comparison_that_measures_the_truth(setup, tmp_path):
    # the scaling study's comparisons with the finest truth read its digest: the tables must be the same, value
    # for value, for every candidate whose deposit reach is the digest's (here both: tiny's reach is its voxels')
    config, terrain_path, truth, candidates = _digest_inputs(setup, tmp_path)
    digest = tmp_path / "digest.h5"
    assert main(["digest-truth", "--config", CONFIG_PATH, "--truth", str(truth), "--terrain", str(terrain_path),
                 "--out", str(digest)]) == 0
    for name, candidate in candidates.items():
        common = ["metrics", "--config", CONFIG_PATH, "--threads", "1", "--no-density", "--no-motion",
                  "--truth", str(truth), "--terrain", str(terrain_path), "--candidate", str(candidate),
                  "--label", f"bend/{name}"]
        assert main([*common, "--out", str(tmp_path / f"{name}-measured.csv")]) == 0
        assert main([*common, "--truth-digest", str(digest), "--out", str(tmp_path / f"{name}-digest.csv")]) == 0
        for suffix, columns in (("", COMPARISON_COLUMNS), ("_profile", PROFILE_COLUMNS)):
            measured, read = (read_table(tmp_path / f"{name}-{kind}{suffix}.csv", columns) for kind in ("measured", "digest"))
            pd.testing.assert_frame_equal(read, measured, check_exact=True)
        assert np.isfinite(_values(read_table(tmp_path / f"{name}-digest.csv", COMPARISON_COLUMNS),
                                   "iou_time_averaged", "1")).all()


def test_a_digest_of_another_truth_or_for_other_settings_is_refused_and_another_reach_is_measured(setup, tmp_path,
                                                                                                  caplog):
    from riverstudy.metrics.truth_digest import TruthDigest, write_truth_digest
    from riverstudy.terrain.generate import load_terrain

    config, terrain_path, truth, candidates = _digest_inputs(setup, tmp_path)
    terrain = load_terrain(terrain_path)
    settings = MetricSettings.from_config(config)
    digest = tmp_path / "digest.h5"
    import h5py

    with ParticleSequenceReader(truth) as reader, h5py.File(digest, "w") as handle:
        write_truth_digest(handle, reader, terrain, settings, config["simulation"]["resolutions"]["low"])
    other = _write(tmp_path / "other.h5", [_slab(terrain, config["simulation"]["resolutions"]["high"])] * FRAMES,
                   config["simulation"]["resolutions"]["high"])
    with ParticleSequenceReader(candidates["fine"]) as candidate, TruthDigest(digest) as read:
        with ParticleSequenceReader(other) as wrong, pytest.raises(ValueError, match="not a digest of"):
            compare_sequences(candidate, wrong, terrain, settings, "bend/fine", motion_metrics=False,
                              truth_digest=read)
        coarser = MetricSettings(**{**settings.__dict__, "width_min_particles": settings.width_min_particles + 1})
        with ParticleSequenceReader(truth) as reader, pytest.raises(ValueError, match="metrics settings"):
            compare_sequences(candidate, reader, terrain, coarser, "bend/fine", motion_metrics=False,
                              truth_digest=read)
        with ParticleSequenceReader(truth) as reader, pytest.raises(ValueError, match="motion"):
            compare_sequences(candidate, reader, terrain, settings, "bend/fine", truth_digest=read)
        # a wider deposit reach than the digest's (more voxels of support): the truth is measured, with a warning
        wider = MetricSettings(**{**settings.__dict__,
                                  "occupancy_support_voxels": settings.occupancy_support_voxels + 1})
        with ParticleSequenceReader(truth) as reader:
            measured = compare_sequences(candidate, reader, terrain, wider, "bend/fine", motion_metrics=False)
            with caplog.at_level("WARNING"):
                read_again = compare_sequences(candidate, reader, terrain, wider, "bend/fine", motion_metrics=False,
                                               truth_digest=read)
    assert "measured again" in caplog.text
    pd.testing.assert_frame_equal(read_again.table, measured.table, check_exact=True)
    # the CLI refuses a digest with the motion metrics on before any compute
    assert main(["metrics", "--config", CONFIG_PATH, "--truth", str(truth), "--terrain", str(terrain_path),
                 "--candidate", str(candidates["fine"]), "--label", "bend/fine", "--truth-digest", str(digest),
                 "--out", str(tmp_path / "x.csv")]) != 0
    assert not (tmp_path / "x.csv").exists()
