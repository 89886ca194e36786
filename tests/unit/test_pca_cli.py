"""``riverstudy deform-pca``: streamed two-pass run over H5Part files, outputs, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from riverstudy.cli import main
from riverstudy.config import load_config
from riverstudy.deform.pca.method import FitOptions, fit_transforms, set_statistics
from riverstudy.deform.pca.sequence import Correspondence
from riverstudy.io.particles import ParticleSequenceWriter, read_sequence
from riverstudy.terrain.from_config import terrain_from_config
from riverstudy.terrain.generate import save_terrain

TINY = Path(__file__).resolve().parents[2] / "workflows" / "config" / "tiny.yaml"
FRAMES = 3


def water_frames(terrain, rng, count, frames):
    """Channel water drifting downstream, one (positions, velocities) per frame."""
    s = rng.uniform(terrain.emitter.s, 0.8 * terrain.outlet_s, count)
    n = rng.uniform(-0.7, 0.7, count) * terrain.halfwidth(s)
    lift = rng.uniform(0.0, 0.04, count)
    out = []
    for frame in range(frames):
        s_now = s + 0.03 * frame
        points = terrain.surface_point(s_now, n)
        points[:, 2] += lift
        _, tangent, _ = terrain.centerline_frame(s_now)
        out.append((points, 0.5 * np.column_stack([tangent, np.zeros(count)])))
    return out


def write_sequence(path, frames, radius):
    with ParticleSequenceWriter(path, {"seed": 1, "config": "x: 1"}, particle_radius=radius, frame_rate=20.0) as writer:
        for index, (points, velocities) in enumerate(frames):
            count = len(points)
            writer.write_frame(0.05 * index, points, velocities, np.full(count, 1000.0), np.arange(count))


def saved_terrains(root, config):
    """The tiny study's base and bend terrains, saved as ``root/T0.h5`` and ``root/T1.h5``."""
    base, deformed = terrain_from_config(config, "base"), terrain_from_config(config, "bend")
    save_terrain(base, root / "T0.h5", config)
    save_terrain(deformed, root / "T1.h5", config)
    return base, deformed


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("deform_pca")
    config = load_config(TINY)
    base, deformed = saved_terrains(root, config)
    rng = np.random.default_rng(40)
    radii = config["simulation"]["resolutions"]
    write_sequence(root / "ref.h5", water_frames(base, rng, 3000, FRAMES), radii["high"])
    write_sequence(root / "target.h5", water_frames(deformed, rng, 600, FRAMES), radii["low"])
    write_sequence(root / "short.h5", water_frames(deformed, rng, 600, FRAMES - 1), radii["low"])
    return root, config


def run_stage(root, config_path, variant="standard", target="target.h5", tag="out"):
    argv = ["deform-pca", "--config", str(config_path), "--reference", str(root / "ref.h5"),
            "--target", str(root / target), "--base-terrain", str(root / "T0.h5"),
            "--deformed-terrain", str(root / "T1.h5"), "--variant", variant,
            "--out", str(root / f"{tag}.h5"), "--groups", str(root / f"{tag}.csv"),
            "--diagnostics", str(root / f"{tag}.json")]
    return main(argv), [root / f"{tag}{suffix}" for suffix in (".h5", ".csv", ".json")]


def config_with(root, name, **method_b):
    data = yaml.safe_load(TINY.read_text())
    data["method_b"] = dict(data.get("method_b", {}), **method_b)
    path = root / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("variant,method", [("standard", "B"), ("flow", "B-flow")])
def test_outputs_keep_frames_and_report(study, variant, method):
    root, config = study
    code, (out, groups, diagnostics) = run_stage(root, TINY, variant, tag=f"run-{variant}")
    assert code == 0
    reference, result = read_sequence(root / "ref.h5"), read_sequence(out)
    assert len(result) == len(reference)
    for before, after in zip(reference, result):
        assert after.time == before.time
        np.testing.assert_array_equal(after.ids, before.ids)
        np.testing.assert_array_equal(after.density, before.density)
        assert np.isfinite(after.positions).all() and np.isfinite(after.velocities).all()
        assert not np.allclose(after.positions, before.positions)
    from riverstudy.io.particles import ParticleSequenceReader

    with ParticleSequenceReader(out) as reader:
        assert reader.attrs["method"] == method and reader.attrs["stage"] == "deform-pca"
        assert reader.particle_radius == config["simulation"]["resolutions"]["high"]
        assert reader.attrs["reference_config"] == "x: 1"  # the reference's own provenance is kept
        assert set(json.loads(reader.attrs["timings"])) == {"fit_s", "apply_s", "total_s"}
    table = pd.read_csv(groups, comment="#")
    assert len(table) == config["method_b"]["groups"] and (table["frame"] == -1).all()
    for column in ("count_ref", "count_target", "ref_centroid_x", "target_tangent_z", "ref_axis1_y",
                   "target_std2", "scale_axis1", "det_S", "flags"):
        assert column in table
    assert np.isfinite(table.select_dtypes("number").to_numpy()).all()
    report = json.loads(Path(diagnostics).read_text())
    assert report["method"] == method
    assert report["timings"]["total_s"] >= report["timings"]["fit_s"] > 0
    assert report["particles"] == {"reference": 3000 * FRAMES, "target": 600 * FRAMES}
    assert set(report["degenerate"]) == {"reports", "counts", "ranges"}
    np.testing.assert_allclose(report["det_S"]["-1"], table["det_S"])


def test_streamed_superimposed_fit_equals_in_memory_fit(study):
    root, config = study
    _, (out, _, _) = run_stage(root, TINY, tag="superimposed")
    reference, target = read_sequence(root / "ref.h5"), read_sequence(root / "target.h5")
    base = terrain_from_config(config, "base")
    deformed = terrain_from_config(config, "bend")
    ref_corr, tgt_corr = Correspondence.for_terrain("standard", base), Correspondence.for_terrain("standard", deformed)
    method_b = config["method_b"]
    radii = config["simulation"]["resolutions"]

    def stats(frames, corr, radius):
        points = np.vstack([frame.positions for frame in frames])
        return set_statistics(points, corr.coordinate(points), method_b["groups"], method_b["binning"],
                              origin=corr.origin, quantum=method_b["bin_quantum"] * radius, trim=method_b["range_trim"])

    fit = fit_transforms(stats(reference, ref_corr, radii["high"]), stats(target, tgt_corr, radii["low"]),
                         FitOptions.from_config(method_b, radii["high"]))
    for before, after in zip(reference, read_sequence(out)):
        expected, _ = fit.apply(before.positions, ref_corr.coordinate(before.positions))
        np.testing.assert_allclose(after.positions, expected, atol=1e-9)


def test_per_frame_grouping_with_smoothing(study):
    root, config = study
    path = config_with(root, "per_frame", grouping="per_frame", smoothing_window=3)
    code, (out, groups, diagnostics) = run_stage(root, path, tag="per-frame")
    assert code == 0
    table = pd.read_csv(groups, comment="#")
    assert sorted(table["frame"].unique()) == list(range(FRAMES))
    assert len(table) == FRAMES * config["method_b"]["groups"]
    assert json.loads(Path(diagnostics).read_text())["fits"] == FRAMES
    assert len(read_sequence(out)) == FRAMES


@pytest.mark.parametrize("case", ["missing target", "frame counts differ", "too few particles"])
def test_bad_input_is_an_error_and_writes_nothing(study, case, capsys):
    root, _ = study
    config_path, target = TINY, "target.h5"
    if case == "missing target":
        target = "nowhere.h5"
    elif case == "frame counts differ":
        config_path, target = config_with(root, "paired", grouping="per_frame"), "short.h5"
    else:
        config_path = config_with(root, "greedy", min_group_particles=100000)
    tag = "bad-" + case.replace(" ", "-")
    code, outputs = run_stage(root, config_path, target=target, tag=tag)
    assert code == 2
    assert "error" in capsys.readouterr().err
    assert not any(path.exists() for path in outputs)
    assert not list(root.glob(f"{tag}*"))


def test_correct_in_the_stage_equals_the_correct_stage_on_its_output(study):
    """B+ made in method B's process (--correct) is B corrected by the ``correct`` stage, frame by frame."""
    root, _ = study
    code, (plain, _, _) = run_stage(root, TINY, tag="fused_plain")
    assert code == 0
    assert main(["deform-pca", "--config", str(TINY), "--reference", str(root / "ref.h5"),
                 "--target", str(root / "target.h5"), "--base-terrain", str(root / "T0.h5"),
                 "--deformed-terrain", str(root / "T1.h5"), "--out", str(root / "fused+.h5"),
                 "--groups", str(root / "fused+.csv"), "--diagnostics", str(root / "fused+.json"), "--correct"]) == 0
    assert main(["correct", "--config", str(TINY), "--input", str(plain), "--terrain", str(root / "T1.h5"),
                 "--out", str(root / "separate+.h5"), "--diagnostics", str(root / "separate+.json")]) == 0
    together, apart = read_sequence(root / "fused+.h5"), read_sequence(root / "separate+.h5")
    assert len(together) == len(apart) == FRAMES
    for one, other in zip(together, apart):
        np.testing.assert_array_equal(one.ids, other.ids)
        np.testing.assert_allclose(one.positions, other.positions, rtol=0, atol=1e-12)
        np.testing.assert_allclose(one.density, other.density, rtol=1e-12)
    assert any(np.abs(one.positions - old.positions).max() > 0 for one, old in zip(together, read_sequence(plain)))
    fused_diagnostics = json.loads((root / "fused+.json").read_text())
    separate = json.loads((root / "separate+.json").read_text())
    assert fused_diagnostics["method"] == separate["method"] == "B+"
    assert fused_diagnostics["stage"] == "deform-pca" and fused_diagnostics["method_diagnostics"]["method"] == "B"
    assert fused_diagnostics["overall"]["total"]["iterations"] == separate["overall"]["total"]["iterations"]
    assert fused_diagnostics["timings"]["correct_s"] > 0
    with pytest.raises(KeyError):
        fused_diagnostics["volume_change"]  # the method's entries stay under method_diagnostics
