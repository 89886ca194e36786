"""Issue 19: the faults a user actually hits, injected for real.

- **Full disk**: a small tmpfs as the output folder (``mount -t tmpfs``; skipped, with the reason,
  where mounting is not permitted): ``simulate``, ``deform-field``, ``deform-pca`` (real processes:
  HDF5 used to crash them with SIGSEGV) end with exit 2, one ``error:`` line naming the file, no
  temporary file, and the old outputs intact.
- **Signals**: SIGTERM (what schedulers send) ends a stage like Ctrl-C: one line, exit 143, no
  temporary file.
- **Concurrent invocations**: a second invocation with an edited config (a dry run) does not change
  the config file the jobs of the first read.
- **Clobbered inputs**: an output path that is (or resolves to) an input, or another output, or a
  directory, is refused by every stage before it runs, the input intact.
- **Bad values**: NaN and infinity anywhere in the config, counts beyond their maximum, a YAML alias
  bomb, ``study.name`` that is not a folder name, the memory budget, broken particle-file
  attributes and duplicate ids, a symlink loop, method A's field inverting space.
"""

from __future__ import annotations

import hashlib
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
import yaml

from riverstudy.cli import STAGES, build_parser, main
from riverstudy.config import ConfigError, load_config, load_schema, validate_config
from riverstudy.io.atomic import OutputPathError, atomic_outputs
from riverstudy.stage import PathRole
from riverstudy.study.model import Study
from riverstudy.terrain.generate import load_terrain
from tests.reliability.inputs import (
    STAGE_ARGV,
    TINY,
    assert_nothing_written,
    copy,
    field_argv,
    lines_until,
    metrics_argv,
    pca_argv,
    run_cli,
    simulate_argv,
    start_stage,
    terrain_argv,
    write_config,
    write_water,
)
from tests.workflow.helpers import run_snakemake_cli

WAIT = 300  # seconds: generous, the machine is shared
FAST_A = {"lattice_spacing": 0.08, "correspondences": 200}  # method A in a second or two


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _one_error_line(stderr: str, stage: str) -> str:
    assert "Traceback" not in stderr, stderr[-3000:]
    errors = [line for line in stderr.splitlines() if line.startswith(f"riverstudy {stage}: error:")]
    assert len(errors) == 1, stderr[-3000:]
    return errors[0]


def _temporaries(folder: Path) -> list[Path]:
    return [path for path in folder.iterdir() if ".tmp-" in path.name] if folder.exists() else []


# ============================================================================ full disk
@pytest.fixture
def small_disk(tmp_path):
    """A folder on its own 256 kB tmpfs; yields it with a function that fills it up to ``free`` bytes."""
    folder = tmp_path / "disk"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(folder)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root or CAP_SYS_ADMIN): {mounted.stderr.strip()}")

    def fill(free: int) -> None:
        stat = os.statvfs(folder)
        available = stat.f_bavail * stat.f_frsize
        with open(folder / "filler", "wb") as handle:
            handle.write(b"\0" * max(available - free, 0))

    try:
        yield folder, fill
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


FULL_DISK_CASES = {
    # stage: (argv builder, extra config sections, bytes left free)
    "terrain": (terrain_argv, {}, 24_000),
    "metrics": (metrics_argv, {}, 2_000),
    "simulate": (simulate_argv, {}, 24_000),
    "deform-field": (field_argv, {"method_a": FAST_A}, 48_000),
    "deform-pca": (pca_argv, {}, 48_000),
}


@pytest.mark.parametrize("stage", sorted(FULL_DISK_CASES))
def test_full_disk_fails_with_one_line_and_keeps_the_old_outputs(inputs, small_disk, tmp_path, stage):
    folder, fill = small_disk
    builder, sections, free = FULL_DISK_CASES[stage]
    config = write_config(tmp_path / "config.yaml", **sections)
    argv, outputs = builder(inputs, folder, config=config)
    for path in outputs:  # the outputs of an earlier run
        path.write_text(f"old {path.name}\n")
    fill(free)
    result = run_cli(argv, timeout=WAIT)
    assert result.returncode == 2, (result.returncode, result.stderr[-3000:])
    line = _one_error_line(result.stderr, stage)
    assert "No space left on device" in line and "nothing was written under that name" in line, line
    assert any(str(path) in line for path in outputs), line
    assert len(result.stderr) < 20_000, "HDF5's error stack leaked"
    assert not _temporaries(folder)
    for path in outputs:
        assert path.read_text() == f"old {path.name}\n"


def test_a_refused_write_of_any_output_is_reported_for_that_file(tmp_path):
    """The library level of the same: a text output and an HDF5 output on a disk that refuses writes
    (simulated with an exception from ``os.pwrite``/``write``), the error naming each file."""
    import errno

    from riverstudy.io import hdf5
    from riverstudy.io.atomic import OutputWriteError, write_text_atomic

    real = os.pwrite

    def refuse(fd, data, offset):
        raise OSError(errno.EDQUOT, "Disk quota exceeded")

    hdf5.os.pwrite = refuse
    try:
        with pytest.raises(OutputWriteError, match=re.escape(f"cannot write {tmp_path / 'x.h5'}: Disk quota")):
            with atomic_outputs(tmp_path / "x.h5") as (tmp,), hdf5.hdf5_output(tmp) as handle:
                handle.create_dataset("a", data=np.arange(10_000.0))
    finally:
        hdf5.os.pwrite = real
    assert list(tmp_path.iterdir()) == []

    original = Path.write_text

    def write_text(self, *args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    Path.write_text = write_text
    try:
        with pytest.raises(OutputWriteError, match=re.escape(f"cannot write {tmp_path / 'y.json'}: Read-only")):
            write_text_atomic(tmp_path / "y.json", "{}")
    finally:
        Path.write_text = original
    assert list(tmp_path.iterdir()) == []


# =============================================================================== signals
def _signal_after_line(process: subprocess.Popen, marker: str, signum: int) -> str:
    """Send ``signum`` once ``process`` logs ``marker``; all it logged."""
    lines = lines_until(process, marker, WAIT)
    assert process.poll() is None, "the stage ended before the signal:\n" + "".join(lines)
    process.send_signal(signum)
    rest = process.stderr.read()
    process.wait(timeout=WAIT)
    process.stderr.close()
    return "".join(lines) + rest


SIGNALLED_FRAMES = 40  # a run of a few tenths of a second: the signal is sent after its first frame
SIGNAL_CASES = {
    "simulate SIGTERM": ("simulate", signal.SIGTERM, f"frame 1/{SIGNALLED_FRAMES}"),
    "deform-field SIGTERM": ("deform-field", signal.SIGTERM, "method A frame 1/"),
    "simulate SIGINT": ("simulate", signal.SIGINT, f"frame 1/{SIGNALLED_FRAMES}"),
}


@pytest.mark.parametrize("case", sorted(SIGNAL_CASES))
def test_a_signal_ends_a_stage_with_one_line_and_no_temporary_file(inputs, tmp_path, case):
    stage, signum, marker = SIGNAL_CASES[case]
    if stage == "simulate":
        config = write_config(tmp_path / "long.yaml", simulation={"frames": SIGNALLED_FRAMES})
        argv, outputs = simulate_argv(inputs, tmp_path / "out", config=config)
    else:
        config = write_config(tmp_path / "fast.yaml", method_a=FAST_A)
        reference = write_water(tmp_path / "long.h5", load_terrain(inputs.base), 0.008, count=2000, frames=150,
                                seed=3)
        argv, outputs = field_argv(inputs, tmp_path / "out", config=config, reference=reference)
    process = start_stage(argv)
    stderr = _signal_after_line(process, marker, signum)
    assert process.returncode == 128 + signum, stderr[-3000:]
    line = _one_error_line(stderr, stage)
    assert f"interrupted by {signal.Signals(signum).name}" in line
    assert_nothing_written(outputs)


def test_a_stage_whose_log_is_not_read_waits_so_a_late_signal_still_lands(inputs, tmp_path):
    """CI's failure: the test, starved of the processor, read method A's "frame 1" after the stage had
    run all its frames, and the signal found it finished (exit 0). The log pipe of ``start_stage`` is
    one page, so a stage that logs more than that unread waits for the reader; here the reader sleeps
    for longer than the whole run takes (about 1.2 s) before it looks."""
    config = write_config(tmp_path / "fast.yaml", method_a=FAST_A)
    reference = write_water(tmp_path / "long.h5", load_terrain(inputs.base), 0.008, count=2000, frames=150, seed=3)
    argv, outputs = field_argv(inputs, tmp_path / "out", config=config, reference=reference)
    process = start_stage(argv)
    time.sleep(5.0)
    stderr = _signal_after_line(process, "method A frame 1/", signal.SIGTERM)
    assert process.returncode == 128 + signal.SIGTERM, stderr[-3000:]
    assert "interrupted by SIGTERM" in _one_error_line(stderr, "deform-field")
    assert_nothing_written(outputs)


def test_a_signal_inside_an_hdf5_write_waits_for_its_end(tmp_path):
    """SIGTERM arriving while HDF5 calls back into Python (the guarded writer) is raised after the
    HDF5 call, not inside it (HDF5 would take it for a failed write and crash)."""
    from riverstudy import interrupts
    from riverstudy.io.particles import ParticleSequenceReader, ParticleSequenceWriter

    raised_in_write = []

    with interrupts.handled():
        with pytest.raises(interrupts.Interrupted) as caught:
            with ParticleSequenceWriter(tmp_path / "x.h5", {}, 0.01, 20.0) as writer:
                from riverstudy.io import hdf5

                original = hdf5.WriteGuard.write

                def write(self, data):
                    if not raised_in_write:
                        raised_in_write.append(True)
                        os.kill(os.getpid(), signal.SIGTERM)  # delivered inside HDF5's callback
                    return original(self, data)

                hdf5.WriteGuard.write = write
                try:
                    for index in range(3):
                        writer.write_frame(0.1 * index, np.zeros((50, 3)), np.zeros((50, 3)), np.ones(50),
                                           np.arange(50))
                finally:
                    hdf5.WriteGuard.write = original
    assert caught.value.signum == signal.SIGTERM and raised_in_write
    assert list(tmp_path.iterdir()) == []
    with ParticleSequenceWriter(tmp_path / "y.h5", {}, 0.01, 20.0) as writer:  # HDF5 still works
        writer.write_frame(0.0, np.zeros((5, 3)), np.zeros((5, 3)), np.ones(5), np.arange(5))
    with ParticleSequenceReader(tmp_path / "y.h5") as reader:
        assert len(reader) == 1


# ================================================================== concurrent invocations
def _planned_config(output: str, rule_command: str) -> Path:
    """The --config path in the printed shell command of a planned ``riverstudy <rule_command>`` job."""
    found = re.findall(rf"riverstudy {rule_command} --config (\S+)", output)
    assert found, output[-3000:]
    assert len(set(found)) == 1
    return Path(found[0])


def test_a_second_invocation_with_another_config_leaves_the_running_jobs_config_alone(tmp_path):
    """Invocation X (the tiny study) plans its jobs; a second invocation Y with method_b.groups
    edited, a dry run as a user would start while X runs, must not touch the file X's jobs read."""
    workdir = tmp_path / "work"
    workdir.mkdir()
    edited = write_config(tmp_path / "edited.yaml", method_b={"groups": 3})
    first = run_snakemake_cli("--configfile", str(TINY), "-n", "-p", "--directory", str(workdir))
    x_config = workdir / _planned_config(first.stdout + first.stderr, "deform-pca")
    assert x_config.parent == workdir / "results" / "tiny" / "configs"
    before, stamp = x_config.read_bytes(), x_config.stat().st_mtime_ns
    assert load_config(x_config)["method_b"]["groups"] == 6

    second = run_snakemake_cli("--configfile", str(edited), "-n", "-p", "--directory", str(workdir))
    y_config = workdir / _planned_config(second.stdout + second.stderr, "deform-pca")
    assert y_config != x_config
    assert x_config.read_bytes() == before and x_config.stat().st_mtime_ns == stamp
    assert load_config(x_config)["method_b"]["groups"] == 6  # what X's running deform_pca reads
    assert load_config(y_config)["method_b"]["groups"] == 3
    assert not (workdir / "results" / "tiny" / "config.yaml").exists()  # no shared, rewritten file


@pytest.mark.slow
def test_an_edited_config_reruns_only_what_reads_the_edit_and_keeps_the_finished_config(tiny_study, tmp_path):
    """On the finished tiny study, a dry run with method_b.groups edited plans the method B jobs
    (their fingerprint changed) and what depends on them - not the simulations, terrains or method
    A, although the effective config's file name changed - and leaves the config the finished
    jobs read as it was."""
    from tests.workflow.helpers import planned_jobs

    configs = tiny_study / "results" / "tiny" / "configs"
    finished = {path: path.read_bytes() for path in configs.iterdir()}
    assert len(finished) == 1
    edited = write_config(tmp_path / "edited.yaml", method_b={"groups": 3})
    run = run_snakemake_cli("--configfile", str(edited), "-n", cwd=tiny_study)
    jobs = planned_jobs(run.stdout + run.stderr)
    assert "deform_pca" in jobs and not {"terrain", "simulate", "deform_field", "deform_transfer"} & set(jobs), jobs
    assert {path: path.read_bytes() for path in finished} == finished


def test_the_effective_config_file_is_named_by_its_content_and_never_rewritten(tmp_path):
    tiny = load_config(TINY)
    study = Study.from_config(tiny, tmp_path)
    path = study.write_config()
    assert path.parent == tmp_path / "tiny" / "configs" and load_config(path) == tiny
    stamp = path.stat().st_mtime_ns
    assert Study.from_config(load_config(TINY), tmp_path).write_config() == path
    assert path.stat().st_mtime_ns == stamp
    other = Study.from_config(load_config(TINY, ["method_b.groups=3"]), tmp_path).write_config()
    assert other != path and path.stat().st_mtime_ns == stamp


# ========================================================================= clobbered inputs
def _value_for(action) -> str:
    if action.choices:
        return sorted(action.choices)[0]
    if action.type in (int, float):
        return "1"
    return "x"


def _stage_argv_with_one_file(stage: str, victim: Path) -> tuple[list[str], list[str]]:
    """argv of ``stage`` with every path argument set to ``victim`` (the options set), others filled."""
    parser = build_parser(stage)
    stage_parser = parser._subparsers._group_actions[0].choices[stage]
    argv, path_options = [stage], []
    for action in stage_parser._actions:
        if not action.option_strings or action.dest in ("help",):
            continue
        option = action.option_strings[-1]
        if isinstance(action.type, PathRole):
            path = victim.with_suffix("") if action.type.suffixes else victim  # a stem: its files are stem.csv, ...
            value = f"name={path}" if action.type.named else str(path)
            argv += [option, value]
            path_options.append(option)
        elif action.required:
            argv += [option, _value_for(action)]
    return argv, path_options


@pytest.mark.parametrize("stage", [name for name, _, _ in STAGES])
def test_every_stage_refuses_to_write_over_its_input(tmp_path, capsys, stage):
    """Every path argument of the stage given the same existing file: the stage refuses before it runs
    and the file is left as it was (every stage declares its outputs: this fails for one that doesn't)."""
    victim = copy(TINY, tmp_path / "victim.csv")  # the extension of table1's first output
    before = _digest(victim)
    argv, options = _stage_argv_with_one_file(stage, victim)
    assert "--config" in options and len(options) >= 2, options
    assert main(argv) == 2
    message = capsys.readouterr().err
    assert message.startswith(f"riverstudy {stage}: error: "), message
    assert re.search(r"is the same file as the (input|output) --\S+ " + re.escape(str(victim)), message), message
    assert _digest(victim) == before
    assert not _temporaries(tmp_path)


CLOBBER_CASES = {
    # (stage, the output option, the input option it is set to)
    "deform-field --out = --reference": ("deform-field", "--out", "--reference"),
    "deform-pca --diagnostics = --reference": ("deform-pca", "--diagnostics", "--reference"),
    "simulate --out = --terrain": ("simulate", "--out", "--terrain"),
    "deform-pca --groups = --out": ("deform-pca", "--groups", "--out"),
    "metrics --profile = --truth": ("metrics", "--profile", "--truth"),
}


def _set_option(argv: list[str], option: str, value: str) -> list[str]:
    argv = list(argv)
    if option in argv:
        argv[argv.index(option) + 1] = value
    else:
        argv += [option, value]
    return argv


def _option_value(argv: list[str], option: str) -> str:
    return argv[argv.index(option) + 1]


@pytest.mark.parametrize("spelling", ["same path", "via ..", "via a symlink"])
@pytest.mark.parametrize("case", sorted(CLOBBER_CASES))
def test_an_output_that_is_an_input_is_refused(inputs, tmp_path, capsys, case, spelling):
    stage, output, source = CLOBBER_CASES[case]
    argv, outputs = STAGE_ARGV[stage](inputs, tmp_path / "out")
    if source == "--out":  # an output given twice: the victim is the first output's file
        victim = tmp_path / "out" / Path(_option_value(argv, "--out")).name
    else:
        victim = copy(Path(_option_value(argv, source)), tmp_path / Path(_option_value(argv, source)).name)
        argv = _set_option(argv, source, str(victim))
    spelled = {
        "same path": victim,
        "via ..": victim.parent / "sub" / ".." / victim.name,
        "via a symlink": tmp_path / "link",
    }[spelling]
    if spelling == "via a symlink":
        spelled.symlink_to(victim)
    (tmp_path / "sub").mkdir(exist_ok=True)
    argv = _set_option(argv, output, str(spelled))
    if source == "--out":
        argv = _set_option(argv, "--out", str(victim))
    before = _digest(victim) if victim.exists() else None
    assert main(argv) == 2
    message = capsys.readouterr().err
    assert "is the same file as the" in message and output in message, message
    assert (_digest(victim) if victim.exists() else None) == before
    assert_nothing_written([path for path in outputs if path != victim])


@pytest.mark.parametrize("output", ["--diagnostics", "--field", "--out"])
def test_an_output_that_is_a_directory_is_refused_before_anything_is_written(inputs, tmp_path, capsys, output):
    argv, outputs = field_argv(inputs, tmp_path / "out")
    folder = Path(_option_value(argv, output))
    folder.mkdir(parents=True)
    assert main(argv) == 2
    message = capsys.readouterr().err
    assert f"{output} {folder} is a directory" in message, message
    assert folder.is_dir()
    assert_nothing_written([path for path in outputs if path != folder])


def test_outputs_are_renamed_together_or_not_at_all(tmp_path):
    """``atomic_outputs``: an output path that turns into a directory while the stage runs stops the
    renames before any: no output appears, no temporary file stays."""
    first, second = tmp_path / "a.h5", tmp_path / "b.json"
    with pytest.raises(OutputPathError, match=f"output {re.escape(str(second))} is a directory"):
        with atomic_outputs(first, second) as (tmp_first, tmp_second):
            tmp_first.write_text("a")
            tmp_second.write_text("b")
            second.mkdir()
    assert sorted(path.name for path in tmp_path.iterdir()) == ["b.json"]
    second.rmdir()
    with atomic_outputs(first, None, second) as (tmp_first, nothing, tmp_second):
        assert nothing is None
        tmp_first.write_text("a")
        tmp_second.write_text("b")
    assert first.read_text() == "a" and second.read_text() == "b"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["a.h5", "b.json"]


def test_a_symlink_loop_is_reported_as_such(inputs, tmp_path, capsys):
    loop = tmp_path / "loop.h5"
    loop.symlink_to(tmp_path / "other.h5")
    (tmp_path / "other.h5").symlink_to(loop)
    for argv, outputs in (field_argv(inputs, tmp_path / "out", reference=loop),
                          metrics_argv(inputs, tmp_path / "out", terrain=loop),
                          field_argv(inputs, tmp_path / "out", config=loop)):
        assert main(argv) == 2
        message = capsys.readouterr().err
        assert f"{loop} is a symbolic link loop" in message and "does not exist" not in message, message
        assert_nothing_written(outputs)
    from riverstudy.io.particles import ParticleFileError, ParticleSequenceReader

    with pytest.raises(ParticleFileError, match="particle file is a symbolic link loop"):
        ParticleSequenceReader(loop)


# ============================================================================ config values
def _number_paths(schema: dict, prefix: tuple = ()):
    """(path, kind) of every number and integer of the schema's properties (one deformation named
    'bend', the first item of number arrays)."""
    kind = schema.get("type")
    kinds = kind if isinstance(kind, list) else [kind]
    if "number" in kinds or "integer" in kinds:
        yield prefix, "number" if "number" in kinds else "integer"
        return
    if "array" in kinds and isinstance(schema.get("items"), dict):
        yield from _number_paths(schema["items"], prefix + (0,))
        return
    for name, subschema in schema.get("properties", {}).items():
        yield from _number_paths(subschema, prefix + (name,))
    if isinstance(schema.get("additionalProperties"), dict) and prefix == ("deformations",):
        yield from _number_paths(schema["additionalProperties"], prefix + ("bend",))


NUMBERS = sorted(path for path, kind in _number_paths(load_schema()) if kind == "number")
INTEGERS = sorted(path for path, kind in _number_paths(load_schema()) if kind == "integer")


def _full_config() -> dict:
    """The tiny config with every key present (defaults filled, one terrain bend): every number path exists."""
    config = load_config(TINY)
    config["terrain"]["bends"] = [{"center": 0.5, "spread": 0.1, "amplitude": 0.0}]
    change = load_schema()["properties"]["deformations"]["additionalProperties"]["properties"]["change"]
    config["deformations"]["bend"]["change"] = {key: [0.0, 0.0, 0.0] if key == "offset" else 0.0
                                                for key in change["properties"]}
    # a user's terrain pair (the section has no defaults): every key given, the files never read here
    config["terrain"]["height_map"] = {"heights": "base.npy", "centerline": "base.csv", "spacing": 0.01,
                                       "halfwidth": 0.1, "origin": [0.0, 0.0], "scale": 1.0, "offset": 0.0,
                                       "emitter_s": 0.0, "emitter_height": 0.05, "outlet_margin": 0.0}
    config["deformations"]["bend"]["height_map"] = {"heights": "bend.npy", "centerline": "bend.csv", "halfwidth": 0.1,
                                                    "scale": 1.0, "offset": 0.0, "emitter_s": 0.0, "spacing": 0.01,
                                                    "origin": [0.0, 0.0]}
    # lists empty by default get one item, so that their numbers are reached too
    high = config["simulation"]["resolutions"]["high"]
    config["scaling"]["levels"], config["scaling"]["cluster_levels"] = [high, 0.75 * high], [0.5 * high]
    config["simulation"]["seeds"]["replicates"] = [97]
    return config


def _with_value(config: dict, path: tuple, value) -> dict:
    config = yaml.safe_load(yaml.safe_dump(config))
    node = config
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return config


@pytest.mark.parametrize("value", [float("inf"), float("-inf"), float("nan")], ids=["inf", "-inf", "nan"])
def test_no_number_of_the_config_may_be_nan_or_infinite(value):
    base = _full_config()
    assert len(NUMBERS) > 50
    for path in NUMBERS:
        key = ".".join(str(part) for part in path)
        with pytest.raises(ConfigError) as error:
            validate_config(_with_value(base, path, value))
        message = str(error.value)
        assert f"key '{key}': value {value!r} is not a finite number" in message, message
        assert message.count("\n") == 1, message  # that error alone, not every bound NaN also fails


@pytest.mark.parametrize("stage", ["terrain", "simulate"])
@pytest.mark.parametrize("override", ["terrain.channel_depth=.inf", "simulation.resolutions.high=.nan"])
def test_a_non_finite_override_is_rejected_by_the_stage(inputs, tmp_path, capsys, stage, override):
    argv, outputs = STAGE_ARGV[stage](inputs, tmp_path / "out")
    assert main(argv + ["--set", override]) == 2
    key, _, text = override.partition("=")
    message = capsys.readouterr().err
    assert f"key '{key}': value {yaml.safe_load(text)!r} is not a finite number" in message, message
    assert_nothing_written(outputs)


def test_every_count_has_a_maximum_named_in_the_message():
    schema = load_schema()
    base = _full_config()
    assert len(INTEGERS) > 20
    for path in INTEGERS:
        node = schema
        for part in path:
            node = node["items"] if isinstance(part, int) else (
                node["properties"][part] if part in node.get("properties", {}) else node["additionalProperties"])
        key = ".".join(str(part) for part in path)
        assert "maximum" in node, f"{key} has no maximum"
        with pytest.raises(ConfigError, match=re.escape(f"key '{key}': value {node['maximum'] + 1} is out of range; "
                                                        f"allowed: <= {node['maximum']}")):
            validate_config(_with_value(base, path, node["maximum"] + 1))
    for key, value in (("frames", 1_000_000_000_000), ("groups", 1_000_000_000)):
        section = "simulation" if key == "frames" else "method_b"
        with pytest.raises(ConfigError, match=f"key '{section}.{key}': value {value} is out of range; allowed: <="):
            validate_config(_with_value(base, (section, key), value))


MEMORY_CASES = {
    # stage: (extra config, the knob the message names)
    "simulate": ({"simulation": {"frames": 1000}}, "simulation.frames"),
    "deform-field": ({}, "method_a.lattice_spacing"),
    "deform-pca": ({"method_b": {"groups": 1000}}, "method_b.groups"),
    "metrics": ({}, "metrics.voxel_size"),
}


@pytest.mark.parametrize("stage", sorted(MEMORY_CASES))
def test_the_memory_budget_is_checked_before_allocating(inputs, tmp_path, capsys, stage):
    sections, knob = MEMORY_CASES[stage]
    sections = dict(sections, study={"memory_budget_mb": 1})
    config = write_config(tmp_path / "budget.yaml", **sections)
    argv, outputs = STAGE_ARGV[stage](inputs, tmp_path / "out", config=config)
    started = time.perf_counter()
    assert main(argv) == 2
    message = capsys.readouterr().err
    assert re.search(r"would need about [\d,]+ MB, above the memory budget study.memory_budget_mb = 1 MB", message)
    assert knob in message, message
    assert_nothing_written(outputs)
    assert time.perf_counter() - started < WAIT


def _alias_bomb(levels: int = 8) -> str:
    lists = ["&a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    lists += [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels + 1)]
    return "study:\n  name: [" + ", ".join(lists) + "]\nterrain: {}\n"


def test_a_yaml_alias_bomb_is_refused_at_once_with_a_short_message(inputs, tmp_path):
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(_alias_bomb())
    assert len(bomb.read_text()) < 1300
    argv, outputs = STAGE_ARGV["terrain"](inputs, tmp_path / "out", config=bomb)
    started = time.perf_counter()
    result = run_cli(argv, timeout=120)
    assert result.returncode == 2, result.stderr[-2000:]
    line = _one_error_line(result.stderr, "terrain")
    assert "expands to more than 100,000 values" in line and len(result.stderr) < 2000
    assert time.perf_counter() - started < 60
    assert_nothing_written(outputs)
    # the Snakefile validates with the same function
    workflow = run_snakemake_cli("--configfile", str(bomb), "-n", "--directory", str(tmp_path), check=False)
    assert workflow.returncode != 0 and "expands to more than 100,000 values" in workflow.stderr + workflow.stdout
    assert len(workflow.stderr + workflow.stdout) < 20_000


def test_error_messages_quote_only_a_prefix_of_a_long_value():
    long_name = "x" * 100_000
    with pytest.raises(ConfigError) as error:
        validate_config({"study": {"name": long_name}, "terrain": {}})
    assert len(str(error.value)) < 500 and "(100002 characters)" in str(error.value)
    with pytest.raises(ConfigError) as error:
        validate_config({"study": {"name": "t", "threads": [[1] * 100] * 100}, "terrain": {}})
    assert len(str(error.value)) < 500


@pytest.mark.parametrize("name", [".", "..", "x" * 300, "a/b", ".hidden", "-rf", ""])
def test_study_name_must_be_a_plain_folder_name(name):
    with pytest.raises(ConfigError, match=r"key 'study\.name': value "):
        validate_config({"study": {"name": name}, "terrain": {}})


def test_study_names_that_are_folder_names_are_accepted(tmp_path):
    for name in ("tiny", "paper_2", "bend.v2", "A-1", "_x", "x" * 64):
        config = validate_config({"study": {"name": name}, "terrain": {}})
        results = Study.from_config(config, tmp_path).results
        assert results.parent == tmp_path and results.name == name


# ================================================================== particle-file attributes
def _spoiled(kind: str, valid: Path, bad: Path) -> list[str]:
    copy(valid, bad)
    name = re.escape(str(bad))
    with h5py.File(bad, "a") as handle:
        for step in handle.values():
            step.attrs.pop("crc32", None)  # as another tool writes: the checks below, not the checksum, fire
        if kind.startswith("radius"):
            handle.attrs["particle_radius"] = {"radius 0": 0.0, "radius NaN": np.nan, "radius 1e-9": 1e-9}[kind]
            return [name, "root attribute 'particle_radius' is", r"expected a finite number of m in \[1e-05, 10\]"]
        if kind == "frame rate 0":
            handle.attrs["frame_rate"] = 0.0
            return [name, "root attribute 'frame_rate' is 0.0", "expected a finite number of frames per second"]
        if kind == "NaN time":
            handle["Step#1"].attrs["TimeValue"] = np.nan
            return [name, "Step#1 has TimeValue nan; expected a finite time"]
        if kind == "times not increasing":
            handle["Step#2"].attrs["TimeValue"] = handle["Step#0"].attrs["TimeValue"]
            return [name, "Step#2 is at TimeValue", "not after Step#1", "strictly increasing"]
        if kind == "duplicate ids":
            ids = handle["Step#1"]["id"]
            ids[7] = ids[3]
            return [name, r"Step#1 holds 1 particle id\(s\) more than once: id \d+ at particles 3 and 7",
                    "unique ids"]
    raise AssertionError(kind)


ATTRIBUTE_KINDS = ["radius 0", "radius NaN", "radius 1e-9", "frame rate 0", "NaN time", "times not increasing",
                   "duplicate ids"]
READERS = {"deform-field": "reference", "deform-pca": "reference", "metrics": "candidate"}


@pytest.mark.parametrize("stage", sorted(READERS))
@pytest.mark.parametrize("kind", ATTRIBUTE_KINDS)
def test_bad_particle_file_attributes_are_rejected_naming_the_file(inputs, tmp_path, capsys, stage, kind):
    role = READERS[stage]
    valid = inputs.reference if role == "reference" else inputs.deformed
    bad = tmp_path / f"bad-{role}.h5"
    patterns = _spoiled(kind, valid, bad)
    argv, outputs = STAGE_ARGV[stage](inputs, tmp_path / "out", **{role: bad})
    assert main(argv) == 2
    message = capsys.readouterr().err
    for pattern in patterns:
        assert re.search(pattern, message), f"{pattern!r} not in:\n{message}"
    assert_nothing_written(outputs)


# ========================================================================== method A inverting
@pytest.fixture(scope="module")
def strong_bend(inputs, tmp_path_factory):
    """A sharp bend at strength 10 (its terrain and config), where method A's field folds space over."""
    root = tmp_path_factory.mktemp("strong")
    config = write_config(root / "strong.yaml")
    raw = yaml.safe_load(config.read_text())
    raw["deformations"] = {"bend": {"strength": 10.0, "change": {},
                                    "add_bends": [{"center": 0.6, "spread": 0.08, "amplitude": 0.02}]}}
    config.write_text(yaml.safe_dump(raw))
    assert main(["terrain", "--config", str(config), "--name", "bend", "--out", str(root / "bend10.h5")]) == 0
    return config, root / "bend10.h5"


def test_an_inverting_field_is_flagged_in_the_diagnostics_and_the_metrics(inputs, strong_bend, tmp_path):
    import json

    config, bend10 = strong_bend
    argv, outputs = field_argv(inputs, tmp_path / "out", config=config, deformed=bend10)
    assert main(argv) == 0
    diagnostics = json.loads(outputs[2].read_text())
    inverted = diagnostics["inverted"]
    assert diagnostics["volume_change"]["min"] <= -1.0
    assert inverted["particle_frames"] > 0 and 0 < inverted["fraction"] <= 1
    assert inverted["fraction"] == inverted["particle_frames"] / diagnostics["particles_total"]
    truth = write_water(tmp_path / "truth10.h5", load_terrain(bend10), 0.008, seed=3)
    argv, metrics_outputs = metrics_argv(inputs, tmp_path / "metrics", config=config, candidate=outputs[0],
                                         truth=truth, terrain=bend10)
    assert main(argv + ["--method-diagnostics", str(outputs[2]), "--no-density"]) == 0
    table = pd.read_csv(metrics_outputs[0], comment="#")
    row = table[table.metric == "volume_change_inverted_fraction"]
    assert len(row) == 1 and row.value.iloc[0] == pytest.approx(inverted["fraction"])


def test_a_field_that_does_not_invert_reports_zero(inputs, tmp_path):
    import json

    config = write_config(tmp_path / "fast.yaml", method_a=FAST_A)
    argv, outputs = field_argv(inputs, tmp_path / "out", config=config)
    assert main(argv) == 0
    inverted = json.loads(outputs[2].read_text())["inverted"]
    assert inverted["particle_frames"] == 0 and inverted["fraction"] == 0.0

