"""Issue 9, item 2: interrupted runs.

- A real ``riverstudy simulate`` and a real ``riverstudy deform-field`` process, SIGKILLed in
  the middle of writing their sequence, leave no file under any final output name (only a
  ``.tmp-<pid>`` file, which no rule ever reads).
- The workflow, interrupted twice while the reference simulation is being written (Ctrl-C, i.e.
  SIGINT to Snakemake's process group; then SIGKILL of Snakemake and every process it started,
  as a crash or a lost node would), resumes with ``snakemake --unlock`` and
  ``--rerun-incomplete`` and produces exactly the files of the
  uninterrupted tiny study (the session's ``tiny_study``): bit-identical particle data, since
  the runs are deterministic at a fixed thread count, and the same diagnostics up to timings.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import psutil
import pytest

from riverstudy.cli import main
from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.terrain.generate import load_terrain
from tests.reliability.inputs import (TINY, field_argv, lines_until, simulate_argv, start_stage, write_config,
                                      write_water)
from tests.workflow.helpers import SNAKEFILE, default_interrupt, snakemake_env

WAIT = 300  # seconds: generous, the machine is shared


def _kill_after_line(process: subprocess.Popen, marker: str) -> list[str]:
    """SIGKILL ``process`` as soon as it logs a line containing ``marker``; the lines read."""
    lines = lines_until(process, marker, WAIT)
    still_running = process.poll() is None
    process.kill()
    process.wait()
    process.stderr.close()
    assert still_running, "the stage finished before it could be killed (make its input longer):\n" + "".join(lines)
    assert any(marker in line for line in lines), "".join(lines[-20:])
    return lines


def _temporaries(folder: Path) -> list[Path]:
    # Snakemake removes the (then empty) output folder of a failed job
    return [path for path in folder.iterdir() if ".tmp-" in path.name] if folder.exists() else []


def test_killed_simulation_leaves_no_final_file(inputs, tmp_path):
    config = write_config(tmp_path / "long.yaml", simulation={"frames": 40})
    argv, outputs = simulate_argv(inputs, tmp_path / "out", config=config)
    _kill_after_line(start_stage(argv), "frame 1/40")
    assert not any(path.exists() for path in outputs)
    assert [path.name.split(".tmp-")[0] for path in _temporaries(tmp_path / "out")] == ["sim"]


def test_killed_deformation_leaves_no_final_file(inputs, tmp_path):
    frames = 120  # enough that the rest of the run takes seconds after the first frame's log line
    reference = write_water(tmp_path / "long.h5", load_terrain(inputs.base), 0.008, count=2000, frames=frames, seed=3)
    argv, outputs = field_argv(inputs, tmp_path / "out", reference=reference)
    _kill_after_line(start_stage(argv), f"method A frame 1/{frames}")
    assert not any(path.exists() for path in outputs)
    assert _temporaries(tmp_path / "out")  # it was killed while writing
    # and the same command, run again, writes every output in spite of the leftover
    assert main(argv) == 0
    assert all(path.exists() for path in outputs)
    with ParticleSequenceReader(outputs[0]) as result:
        assert len(result) == frames


# ------------------------------------------------------------------------- workflow
REFERENCE = Path("results/tiny/sim/base/high-seed1.h5")
REFERENCE_LOG = Path("results/tiny/logs/simulate/base/high-seed1.log")
TARGETS = ["results/tiny/deform/bend/A.h5"]


def _snakemake(workdir: Path, *extra: str) -> subprocess.Popen:
    command = [sys.executable, "-m", "snakemake", "--snakefile", str(SNAKEFILE), "--configfile", str(TINY),
               "--cores", "2", "--directory", str(workdir), *extra]
    with open(workdir / "snakemake.log", "a") as log:
        log.write(f"\n$ {' '.join(command)}\n")
        log.flush()
        # its own session, as in a terminal: Ctrl-C reaches Snakemake and its jobs, nothing else.
        # SIGINT restored to its default: a test run started in the background (e.g. `.ci/run &`)
        # inherits it ignored, and Ctrl-C would then never reach Snakemake.
        return subprocess.Popen(command, cwd=workdir, env=snakemake_env(), stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True, preexec_fn=default_interrupt)


def _log_tail(workdir: Path) -> str:
    return (workdir / "snakemake.log").read_text()[-4000:]


def _wait_for_first_frame(process: subprocess.Popen, workdir: Path, old: set[str] = frozenset()) -> bool:
    """Until the reference simulation has written its first frame (a new temporary file, the frame logged):
    True then; False if the workflow ran to its end before this saw the frame (a starved poll)."""
    folder, log = workdir / REFERENCE.parent, workdir / REFERENCE_LOG
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        started = any(path.suffix == ".h5" and path.name not in old for path in _temporaries(folder))
        # the job's log is truncated when it starts, so once this run's temporary file exists the
        # line is this run's
        if started and log.exists() and "frame 1/" in log.read_text():
            return True
        if process.poll() == 0 and (workdir / REFERENCE).exists():
            return False
        assert process.poll() is None, f"snakemake exited with {process.returncode} before the simulation wrote"
        time.sleep(0.05)
    raise AssertionError("the reference simulation never started writing")


def _descendants(process: subprocess.Popen) -> list[psutil.Process]:
    return psutil.Process(process.pid).children(recursive=True)


def _gone(processes: list[psutil.Process], timeout: float = 30.0) -> list[psutil.Process]:
    _, alive = psutil.wait_procs(processes, timeout=timeout)
    return alive


ATTEMPTS = 3  # the tiny reference takes seconds: on a loaded machine it can finish before the signal lands


def _interrupt_twice(workdir: Path) -> bool:
    """Ctrl-C, then a crash, each while the reference simulation writes; False if the simulation
    finished before a signal reached it (nothing was interrupted: the caller tries again)."""
    sim_folder = workdir / REFERENCE.parent

    # 1. Ctrl-C while the reference simulation writes (after its first frame): its writer removes
    #    the temporary file.
    process = _snakemake(workdir, *TARGETS)
    if not _wait_for_first_frame(process, workdir):
        return False
    jobs = _descendants(process)
    os.killpg(process.pid, signal.SIGINT)  # the group of the session started above
    returncode = process.wait(timeout=WAIT)
    orphans = _gone(jobs)
    for orphan in orphans:  # clean up before failing: only processes this test started
        orphan.kill()
    assert not orphans, f"jobs kept running after Snakemake was interrupted: {orphans}"
    if (workdir / REFERENCE).exists():
        return False
    assert returncode != 0
    assert not _temporaries(sim_folder), "an interrupted writer left its temporary file"

    # 2. The re-run is killed outright (Snakemake and every job: a crash or a lost node).
    leftovers = {path.name for path in _temporaries(sim_folder)}
    process = _snakemake(workdir, "--rerun-incomplete", *TARGETS)
    if not _wait_for_first_frame(process, workdir, leftovers):
        return False
    jobs = _descendants(process)
    for victim in [psutil.Process(process.pid), *jobs]:
        victim.kill()
    process.wait()
    assert not _gone(jobs)
    return not (workdir / REFERENCE).exists()


@pytest.mark.slow
def test_interrupted_workflow_resumes_to_the_same_results(tiny_study, tmp_path):
    for attempt in range(ATTEMPTS):
        workdir = tmp_path / f"interrupted-{attempt}"
        workdir.mkdir()
        if _interrupt_twice(workdir):
            break
    else:
        pytest.fail(f"the reference simulation finished before the interrupt in all {ATTEMPTS} attempts:\n"
                    + _log_tail(workdir))

    # 3. Recover as documented: unlock, re-run with --rerun-incomplete.
    assert _snakemake(workdir, "--unlock").wait(timeout=WAIT) == 0
    resumed = _snakemake(workdir, "--rerun-incomplete", *TARGETS)
    assert resumed.wait(timeout=3 * WAIT) == 0, _log_tail(workdir)

    uninterrupted = tiny_study
    for relative in (REFERENCE, Path(TARGETS[0])):
        _assert_same_sequence(workdir / relative, uninterrupted / relative)
    for name in ("base", "bend"):
        _assert_same_datasets(workdir / f"results/tiny/terrain/{name}.h5", uninterrupted / f"results/tiny/terrain/{name}.h5")
    _assert_same_diagnostics(workdir / "results/tiny/deform/bend/A.json", uninterrupted / "results/tiny/deform/bend/A.json")


def _assert_same_sequence(path: Path, expected: Path) -> None:
    with ParticleSequenceReader(path) as result, ParticleSequenceReader(expected) as reference:
        assert len(result) == len(reference)
        for got, want in zip(result, reference):
            assert got.time == want.time
            for name in ("ids", "positions", "velocities", "density"):
                np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=f"{path} {name}")
        for key in ("steps", "emitted", "removed_outlet", "seed", "config"):
            if key in reference.attrs:
                assert result.attrs[key] == reference.attrs[key], key


def _assert_same_datasets(path: Path, expected: Path) -> None:
    with h5py.File(path) as result, h5py.File(expected) as reference:
        names = []
        reference.visit(lambda name: names.append(name) if isinstance(reference[name], h5py.Dataset) else None)
        assert names
        for name in names:
            np.testing.assert_array_equal(result[name][()], reference[name][()], err_msg=f"{path}:{name}")
        assert result.attrs["params"] == reference.attrs["params"]


TIMING_KEYS = {"timings", "created", "provenance"}


def _assert_same_diagnostics(path: Path, expected: Path) -> None:
    result, reference = json.loads(path.read_text()), json.loads(expected.read_text())
    assert set(result) == set(reference)
    for key in set(reference) - TIMING_KEYS:
        assert result[key] == reference[key], key
    assert result["provenance"]["config"] == reference["provenance"]["config"]
