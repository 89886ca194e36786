"""Issue 9, item 1: every kind of bad input, through the real CLI of every stage that reads it.

Each case asserts exit status 2, a message naming the file or key, the offending value and
what was expected, and that no output (nor a temporary file) was written. The library-level
checks behind these messages have unit tests (tests/unit/test_config.py,
test_particle_files.py, test_vector_field.py, the stage CLI tests); here the whole path from
the command line to the exit status is exercised, for every stage, so a stage that skipped a
check (or crashed with a traceback) fails.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from riverstudy.cli import main
from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.terrain.generate import load_terrain
from tests.reliability.inputs import (
    FRAMES,
    STAGE_ARGV,
    TINY,
    assert_nothing_written,
    copy,
    correct_argv,
    field_argv,
    metrics_argv,
    pca_argv,
    run_cli,
    write_config,
    write_water,
)


def fails_clearly(argv: list[str], outputs: list[Path], capsys, *patterns: str) -> str:
    """Run the stage in-process; assert exit 2, every pattern in the message, nothing written."""
    code = main(argv)
    message = capsys.readouterr().err
    assert code == 2, message
    for pattern in patterns:
        assert re.search(pattern, message), f"{pattern!r} not in:\n{message}"
    assert_nothing_written(outputs)
    return message


# --------------------------------------------------------------------------- configs
def _bad_config(tmp_path: Path, kind: str, inputs) -> tuple[Path, list[str], list[str]]:
    """(config file, extra argv, message patterns) of one kind of bad config."""
    path = tmp_path / f"{kind}.yaml"
    name = re.escape(str(path))
    if kind == "malformed YAML":
        path.write_text("study: {name: tiny\nterrain: [\n")
        return path, [], [name, "is not valid YAML", "line"]
    if kind == "missing file":
        return path, [], [name, "does not exist"]
    if kind == "unreadable file":
        path.mkdir()
        return path, [], [name, "unreadable"]
    if kind == "override":
        return TINY, ["--set", "method_b.groups=0"], [
            "method_b.groups=0", r"key 'method_b.groups': value 0 is out of range; allowed: >= 1"]
    sections, patterns = {
        "unknown key": ({"simulation": {"radius": 0.01}},
                        [r"unknown key\(s\) 'radius' in simulation; allowed keys: .*resolutions"]),
        "wrong type": ({"method_b": {"groups": "many"}},
                       [r"key 'method_b.groups': value 'many' has the wrong type; expected integer"]),
        "negative radius": ({"simulation": {"resolutions": {"low": 0.016, "medium": 0.012, "high": -0.01}}},
                            [r"key 'simulation.resolutions.high': value -0.01 is out of range; allowed: > 0"]),
        "zero groups": ({"method_b": {"groups": 0}},
                        [r"key 'method_b.groups': value 0 is out of range; allowed: >= 1"]),
        "frame rate 0": ({"simulation": {"frame_rate": 0}},
                         [r"key 'simulation.frame_rate': value 0 is out of range; allowed: > 0"]),
        "lattice too coarse": ({"method_a": {"lattice_spacing": 0.5}},
                               [r"key 'method_a.lattice_spacing': value 0.5 is too coarse to place a node inside "
                                r"the water; allowed: < channel width 0.24"]),
        "missing correspondence file": ({"method_a": {"correspondence_file": str(tmp_path / "pairs.csv")}},
                                        [r"key 'method_a.correspondence_file': file .*pairs.csv' does not exist"]),
    }[kind]
    write_config(path, **sections)
    return path, [], [name] + patterns


CONFIG_KINDS = ["malformed YAML", "missing file", "unreadable file", "override", "unknown key", "wrong type",
                "negative radius", "zero groups", "frame rate 0", "lattice too coarse", "missing correspondence file"]


@pytest.mark.parametrize("stage", sorted(STAGE_ARGV))
@pytest.mark.parametrize("kind", CONFIG_KINDS)
def test_bad_config_is_rejected_by_every_stage(inputs, tmp_path, capsys, stage, kind):
    config, extra, patterns = _bad_config(tmp_path, kind, inputs)
    argv, outputs = STAGE_ARGV[stage](inputs, tmp_path / "out", config=config)
    fails_clearly(argv + extra, outputs, capsys, *patterns)


# -------------------------------------------------------------------- particle files
def _spoil(kind: str, valid: Path, bad: Path, inputs) -> list[str]:
    """Write a spoiled copy of ``valid`` at ``bad``; the message patterns that name what is wrong."""
    name = re.escape(str(bad))
    if kind == "missing":
        return [name, "particle file does not exist"]
    if kind == "unreadable":
        bad.mkdir()
        return [name, "not a readable HDF5 file"]
    if kind == "truncated":
        data = valid.read_bytes()
        bad.write_bytes(data[: len(data) // 2])
        return [name, "truncated or corrupted"]
    if kind == "corrupted":
        data = bytearray(valid.read_bytes())
        data[:8] = b"NOTHDF5!"  # the superblock signature: HDF5 cannot even find the file's root
        bad.write_bytes(bytes(data))
        return [name, "not a readable HDF5 file"]
    if kind == "corrupted data":
        with h5py.File(valid) as handle:  # where the particle data of one frame lies in the file
            dataset = handle["Step#1"]["x"].id
            offset, size = dataset.get_offset(), dataset.get_storage_size()
        data = bytearray(valid.read_bytes())
        middle = offset + size // 2
        data[middle:middle + 8] = np.float64(0.123).tobytes()  # a plausible, finite, wrong value
        bad.write_bytes(bytes(data))
        return [name, r"Step#1 dataset 'x' is corrupted: its CRC-32 is 0x[0-9a-f]{8} but the file recorded"]
    if kind == "not a particle file":
        copy(inputs.base, bad)
        return [name, "root attribute 'particle_radius' is missing"]
    copy(valid, bad)
    with h5py.File(bad, "a") as handle:
        last = f"Step#{FRAMES - 1}"
        for step in handle.values():  # as written by another tool: no checksums to fail first
            del step.attrs["crc32"]
        if kind == "NaN position":
            handle[last]["y"][5] = np.nan
            return [name, last, r"particle 5 \(id \d+\)", "y = nan", "expected finite"]
        if kind == "inf velocity":
            handle["Step#1"]["vz"][0] = np.inf
            return [name, "Step#1", r"particle 0 \(id \d+\)", "vz = inf", "expected finite"]
        if kind == "NaN density":
            handle["Step#1"]["density"][7] = np.nan
            return [name, "Step#1", r"particle 7 \(id \d+\)", "density = nan", "expected finite"]
        if kind == "empty step group":
            for field in list(handle["Step#1"]):
                del handle["Step#1"][field]
            return [name, r"Step#1 is missing dataset\(s\) x, y, z, vx, vy, vz, density, id"]
        if kind == "frames missing":
            del handle[last]
            return [name, f"declares {FRAMES} frames but holds {FRAMES - 1}"]
    raise AssertionError(kind)


PARTICLE_KINDS = ["missing", "unreadable", "truncated", "corrupted", "corrupted data", "not a particle file", "NaN position",
                  "inf velocity", "NaN density", "empty step group", "frames missing"]
# (stage, argument) pairs: every place a stage reads a particle sequence
PARTICLE_ROLES = [("deform-field", "reference"), ("deform-pca", "reference"), ("deform-pca", "target"),
                  ("correct", "source"), ("metrics", "candidate"), ("metrics", "truth")]
VALID_FILE = {"reference": "reference", "target": "target", "source": "deformed", "candidate": "deformed",
              "truth": "truth"}


@pytest.mark.parametrize("stage, role", PARTICLE_ROLES, ids=[f"{s}-{r}" for s, r in PARTICLE_ROLES])
@pytest.mark.parametrize("kind", PARTICLE_KINDS)
def test_bad_particle_file_is_rejected(inputs, tmp_path, capsys, stage, role, kind):
    bad = tmp_path / f"bad-{role}.h5"
    patterns = _spoil(kind, getattr(inputs, VALID_FILE[role]), bad, inputs)
    argv, outputs = STAGE_ARGV[stage](inputs, tmp_path / "out", **{role: bad})
    fails_clearly(argv, outputs, capsys, *patterns)


# ---------------------------------------------------------------------- terrain files
TERRAIN_ROLES = [("simulate", "terrain"), ("deform-field", "base"), ("deform-field", "deformed"),
                 ("deform-pca", "base"), ("deform-pca", "deformed"), ("correct", "terrain"), ("metrics", "terrain")]


@pytest.mark.parametrize("stage, role", TERRAIN_ROLES, ids=[f"{s}-{r}" for s, r in TERRAIN_ROLES])
@pytest.mark.parametrize("kind", ["missing", "unreadable", "truncated", "a particle file"])
def test_bad_terrain_file_is_rejected(inputs, tmp_path, capsys, stage, role, kind):
    bad = tmp_path / "terrain.h5"
    patterns = [re.escape(str(bad))]
    if kind == "missing":
        patterns.append("terrain file does not exist")
    elif kind == "unreadable":
        bad.mkdir()
        patterns.append("not a riverstudy terrain file")
    elif kind == "truncated":
        data = inputs.bend.read_bytes()
        bad.write_bytes(data[: len(data) // 3])
        patterns.append("not a riverstudy terrain file")
    else:
        copy(inputs.truth, bad)
        patterns.append(r"not a riverstudy terrain file .*'params'")
    argv, outputs = STAGE_ARGV[stage](inputs, tmp_path / "out", **{role: bad})
    fails_clearly(argv, outputs, capsys, *patterns)


# ------------------------------------------------------------- pairing and empty frames
@pytest.fixture(scope="module")
def short_and_empty(inputs, tmp_path_factory):
    """Sequences that are valid files but wrong for their partner: fewer frames, empty frames, late frames."""
    root = tmp_path_factory.mktemp("pairing")
    base, bend = load_terrain(inputs.base), load_terrain(inputs.bend)
    with ParticleSequenceReader(inputs.truth) as truth, ParticleSequenceReader(inputs.target) as target:
        high, low = truth.particle_radius, target.particle_radius
    nothing = lambda index, positions: positions[:0]  # noqa: E731
    hole = lambda index, positions: positions[:0] if index == 1 else positions  # noqa: E731
    return {
        "short candidate": write_water(root / "short.h5", bend, high, frames=FRAMES - 1, seed=5),
        "short target": write_water(root / "short_target.h5", bend, low, count=400, frames=FRAMES - 1, seed=6),
        "late candidate": write_water(root / "late.h5", bend, high, seed=7, t0=0.5),
        "empty candidate": write_water(root / "empty.h5", bend, high, seed=8, edit=nothing),
        "empty reference": write_water(root / "empty_ref.h5", base, high, seed=9, edit=nothing),
        "holey target": write_water(root / "holey_target.h5", bend, low, count=400, seed=10, edit=hole),
        "holey reference": write_water(root / "holey_ref.h5", base, high, seed=11, edit=hole),
        "holey deformed": write_water(root / "holey_B.h5", bend, high, seed=12, edit=hole,
                                      attrs={"method": "B", "seed": 12}),
    }


def test_frame_count_differs_from_the_paired_sequence(inputs, short_and_empty, tmp_path, capsys):
    short = short_and_empty["short candidate"]
    argv, outputs = metrics_argv(inputs, tmp_path, candidate=short)
    fails_clearly(argv, outputs, capsys, re.escape(str(short)), f"holds {FRAMES - 1} frames but",
                  re.escape(str(inputs.truth)), f"holds {FRAMES}", "must hold the same number of frames")
    # method B pairs frames only when it groups per frame
    per_frame = write_config(tmp_path / "per_frame.yaml", method_b={"grouping": "per_frame"})
    short_target = short_and_empty["short target"]
    argv, outputs = pca_argv(inputs, tmp_path, config=per_frame, target=short_target)
    fails_clearly(argv, outputs, capsys, "per_frame", re.escape(str(short_target)), f"holds {FRAMES - 1}",
                  re.escape(str(inputs.reference)), f"holds {FRAMES} frames")


def test_frames_at_other_times_are_not_paired(inputs, short_and_empty, tmp_path, capsys):
    late = short_and_empty["late candidate"]
    argv, outputs = metrics_argv(inputs, tmp_path, candidate=late)
    fails_clearly(argv, outputs, capsys, r"frame 0: .*late.h5 is at t = 0.5 s but .*truth.h5 at t = 0.2 s",
                  "not paired")


def test_empty_frames_where_a_stage_needs_particles(inputs, short_and_empty, tmp_path, capsys):
    empty = short_and_empty["empty candidate"]
    argv, outputs = metrics_argv(inputs, tmp_path, candidate=empty)
    fails_clearly(argv, outputs, capsys, re.escape(str(empty)), "every frame of the sequence is empty")
    empty_ref = short_and_empty["empty reference"]
    argv, outputs = pca_argv(inputs, tmp_path, reference=empty_ref)
    fails_clearly(argv, outputs, capsys, re.escape(str(empty_ref)), "holds no particle in any frame")
    per_frame = write_config(tmp_path / "per_frame.yaml", method_b={"grouping": "per_frame"})
    holey = short_and_empty["holey target"]
    argv, outputs = pca_argv(inputs, tmp_path, config=per_frame, target=holey)
    fails_clearly(argv, outputs, capsys, re.escape(str(holey)), "frame 1 of the target holds no particle",
                  "use all_frames")


@pytest.mark.parametrize("stage", ["deform-field", "deform-pca", "correct", "metrics"])
def test_an_empty_frame_among_full_ones_is_kept_empty(inputs, short_and_empty, tmp_path, stage):
    """A frame without particles (water not yet arrived, all drained) is data, not an error: the
    stages that map frames keep it empty, the metrics flag it (empty_frame = 1, NaN distances)."""
    argv, outputs = {
        "deform-field": lambda: field_argv(inputs, tmp_path, reference=short_and_empty["holey reference"]),
        "deform-pca": lambda: pca_argv(inputs, tmp_path, reference=short_and_empty["holey reference"],
                                       target=short_and_empty["holey target"]),
        "correct": lambda: correct_argv(inputs, tmp_path, source=short_and_empty["holey deformed"]),
        "metrics": lambda: metrics_argv(inputs, tmp_path, candidate=short_and_empty["holey deformed"]),
    }[stage]()
    assert main(argv) == 0
    if stage == "metrics":
        import pandas as pd

        table = pd.read_csv(outputs[0], comment="#")
        flags = table[table.metric == "empty_frame"].sort_values("frame").value.tolist()
        assert flags == [0.0, 1.0, 0.0]
        return
    with ParticleSequenceReader(outputs[0]) as result:
        assert [result.frame_size(i) for i in range(len(result))][1] == 0
        for frame in result:  # the reader rejects non-finite values
            assert len(frame.ids) == len(np.unique(frame.ids))


# ------------------------------------------------------------------ correspondence CSV
CSV_CASES = {
    "a text value": ("x0,y0,z0,x1,y1,z1\n0.5,0,0.3,0.5,0,0.3\n0.6,abc,0.3,0.6,0,0.3\n",
                     [r"1 row\(s\) hold NaN, inf or non-numbers: data row\(s\) 2"]),
    "an inf value": ("x0,y0,z0,x1,y1,z1\n0.5,0,0.3,0.5,0,0.3\n0.6,0,0.3,inf,0,0.3\n0.7,0,0.3,0.7,0,0.3\n",
                     [r"data row\(s\) 2 "]),
    "a short row": ("x0,y0,z0,x1,y1,z1\n0.5,0,0.3,0.5,0,0.3\n0.5,0,0.3\n0.7,0,0.3,0.7,0,0.3\n",
                    [r"data row\(s\) 2 "]),
    "a long row": ("x0,y0,z0,x1,y1,z1\n0.5,0,0.3,0.5,0,0.3\n0.5,0,0.3,0.5,0,0.3,9\n",
                   ["not a readable CSV file", "Expected 6 fields in line 3, saw 7"]),
    "a missing column": ("x0,y0,z0,x1,y1\n0.5,0,0.3,0.5,0\n",
                         [r"missing column\(s\) z1; a correspondence file needs the columns x0,y0,z0,x1,y1,z1"]),
    "a header only": ("x0,y0,z0,x1,y1,z1\n", [r"no correspondences \(the file has a header but no rows\)"]),
    "nothing": ("", ["correspondence file is empty"]),
    "binary garbage": (b"\x89HDF\r\n\x1a\n\xff\xfe\x00\x00" * 20, ["not a readable CSV file"]),
    "a directory": (None, ["correspondence file is unreadable"]),
}


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_correspondence_csv_with_bad_rows(inputs, tmp_path, capsys, case):
    text, patterns = CSV_CASES[case]
    pairs = tmp_path / "pairs.csv"
    if text is None:
        pairs.mkdir()
    elif isinstance(text, bytes):
        pairs.write_bytes(text)
    else:
        pairs.write_text(text)
    config = write_config(tmp_path / "pairs.yaml", method_a={"correspondence_file": str(pairs)})
    argv, outputs = field_argv(inputs, tmp_path / "out", config=config)
    fails_clearly(argv, outputs, capsys, re.escape(str(pairs)), *patterns)


# ------------------------------------------------------------------- real processes
@pytest.mark.parametrize("case", ["malformed config", "NaN in positions", "truncated terrain"])
def test_real_process_exits_2_without_traceback(inputs, tmp_path, case):
    """The same handling as above holds for ``python -m riverstudy.cli`` (what the workflow runs)."""
    if case == "malformed config":
        config = tmp_path / "bad.yaml"
        config.write_text("study: [\n")
        argv, outputs = field_argv(inputs, tmp_path / "out", config=config)
        expected = "is not valid YAML"
    elif case == "NaN in positions":
        bad = tmp_path / "nan.h5"
        _spoil("NaN position", inputs.reference, bad, inputs)
        argv, outputs = field_argv(inputs, tmp_path / "out", reference=bad)
        expected = "expected finite"
    else:
        bad = tmp_path / "t.h5"
        bad.write_bytes(inputs.bend.read_bytes()[:1000])
        argv, outputs = metrics_argv(inputs, tmp_path / "out", terrain=bad)
        expected = "not a riverstudy terrain file"
    result = run_cli(argv)
    assert result.returncode == 2, result.stderr
    assert expected in result.stderr and "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith(f"riverstudy {argv[0]}: error:")]
    assert len(errors) == 1, result.stderr
    assert_nothing_written(outputs)
    shutil.rmtree(tmp_path / "out", ignore_errors=True)
