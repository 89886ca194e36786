"""Issue 23: the tiny study on a real SLURM cluster, through the SLURM profile, unchanged.

Needs a cluster whose partition ``standard`` (the profile's) has a node up and whose ``sacct``
answers (the executor plugin asks it for job states): ``workflows/profiles/slurm/local-cluster.sh
start`` makes one on this machine (docs/cluster.md). Without one these tests skip, saying why;
with ``RIVERSTUDY_REQUIRE_SLURM=1`` (set by .ci/run) they fail instead; with
``RIVERSTUDY_START_SLURM=1`` the module starts the local cluster itself.

One study serves every check (the study is the expensive part), in a temporary directory:

1. ``snakemake --workflow-profile workflows/profiles/slurm --configfile workflows/config/tiny.yaml``
   with ``--retries 0`` (the profile's one retry would resubmit the job below at once); as soon
   as the reference simulation runs on the cluster and has written its first frame, its SLURM
   job is cancelled (``scancel``). Snakemake should then report that job failed; with
   snakemake-executor-plugin-slurm 2.8.0 it waits for it forever instead (sacct says
   ``CANCELLED by <uid>``, not a state the plugin knows). Either way, a minute later, Ctrl-C
   (SIGINT): Snakemake cancels its other SLURM jobs and stops.
2. The same command again (the profile sets ``--rerun-incomplete``) finishes the study.

Then (a) every job of the study ran as a SLURM job and completed, with the CPUs (``threads``),
memory (``mem_mb``), time limit (``runtime``) and partition that Snakemake asked for, as
``sacct`` reports them; the stages' own threads (``study.threads``) reach SLURM. (b) Every
table under ``tables/``, ``metrics/`` and ``sweep/`` equals the local run's (the session's
``tiny_study``) exactly, timing columns aside. (c) The cancelled job is ``CANCELLED`` in
``sacct``, its output was absent after run 1 and was written in run 2 by a new SLURM job, as were
those of the jobs Ctrl-C cancelled (but one that was cancelled after its rule had finished);
run 2 submitted nothing that run 1 had completed and left nothing marked incomplete.

The only option added for the test, ``--slurm-init-seconds-before-status-checks 5``, makes the
plugin notice finished jobs sooner (its default waits 40 s, right for a real cluster).
"""

from __future__ import annotations

import base64
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

import pytest

from riverstudy.config import load_config
from tests.workflow.helpers import ROOT, SNAKEFILE, assert_same_tables, default_interrupt, snakemake_env

pytestmark = [pytest.mark.slurm, pytest.mark.slow]

PROFILE = ROOT / "workflows" / "profiles" / "slurm"
LOCAL_CLUSTER = PROFILE / "local-cluster.sh"
TINY = ROOT / "workflows" / "config" / "tiny.yaml"
PARTITION = "standard"
# the job to cancel: the reference simulation, which most of the study waits for
VICTIM = ("simulate", (("resolution", "high"), ("seed", "1"), ("terrain", "base")))
VICTIM_OUTPUT = Path("results/tiny/sim/base/high-seed1.h5")
VICTIM_LOG = Path("results/tiny/logs/simulate/base/high-seed1.log")
WAIT = 1800  # seconds for one run: the machine is shared, and every job starts Snakemake twice
EXTRA = ["--slurm-init-seconds-before-status-checks", "5"]
FINAL_STATES = {"COMPLETED", "CANCELLED", "FAILED", "TIMEOUT", "OUT_OF_MEMORY", "NODE_FAIL", "PREEMPTED",
                "BOOT_FAIL", "DEADLINE"}


# --------------------------------------------------------------------------- the cluster
def _run(*command: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


def _probe(*command: str) -> tuple[str, str | None]:
    """A SLURM command's output, or why it gave none."""
    try:
        result = _run(*command, timeout=30)
    except subprocess.TimeoutExpired:
        return "", f"`{' '.join(command)}` did not answer within 30 s"
    if result.returncode != 0:
        return "", f"`{' '.join(command)}` failed: {result.stderr.strip()[-500:]}"
    return result.stdout, None


def cluster_problem() -> str | None:
    """Why the SLURM tests cannot run here, or None."""
    start = f"start a local one-node cluster: {LOCAL_CLUSTER} start"
    if shutil.which("sinfo") is None:
        return f"no SLURM here (sinfo not found); {start}"
    config = Path(os.environ.get("SLURM_CONF", "/etc/slurm/slurm.conf"))
    if not config.exists():  # (SLURM's commands would retry for a minute)
        return f"no SLURM configuration ({config} does not exist); {start}"
    nodes, problem = _probe("sinfo", "-h", "-N", "-p", PARTITION, "-o", "%N|%T")
    if problem:
        return f"{problem} (is slurmctld up? {start})"
    states = dict(line.split("|", 1) for line in nodes.split())
    if not states:
        return f"SLURM has no partition {PARTITION!r} (the profile's slurm_partition)"
    if not any(state in {"idle", "mixed", "allocated", "completing"} for state in states.values()):  # "idle*": not responding
        return f"no node of partition {PARTITION!r} is up: {states}"
    _, problem = _probe("sacct", "-n", "-X", "-S", "now-1hour")
    if problem:
        return f"{problem}: the executor plugin needs sacct (SLURM accounting, slurmdbd)"
    return None


@pytest.fixture(scope="module")
def slurm_cluster() -> dict:
    """The partition's CPUs per node; skips (or fails, if required) without a cluster."""
    if os.environ.get("RIVERSTUDY_START_SLURM") == "1":
        started = _run(str(LOCAL_CLUSTER), "start", timeout=900)
        assert started.returncode == 0, f"{LOCAL_CLUSTER} start failed:\n{started.stdout}\n{started.stderr}"
    problem = cluster_problem()
    if problem is not None:
        if os.environ.get("RIVERSTUDY_REQUIRE_SLURM") == "1":
            pytest.fail(f"RIVERSTUDY_REQUIRE_SLURM=1 but {problem}")
        pytest.skip(problem)
    cpus = _run("sinfo", "-h", "-p", PARTITION, "-o", "%c").stdout.split()
    return {"cpus": max(int(value.rstrip("+")) for value in cpus)}


# --------------------------------------------------------------------------- a run's record
JobKey = tuple[str, tuple[tuple[str, str], ...]]  # rule, sorted wildcards


@dataclass
class Requested:
    threads: int
    mem_mb: int
    runtime: int
    partition: str


@dataclass
class Run:
    log: str
    run_id: str  # the plugin's SLURM job name for this run
    jobs: dict[str, JobKey]  # SLURM job id -> the Snakemake job it ran
    logs: dict[str, Path]  # SLURM job id -> the plugin's log of it (kept unless the job completed)
    requested: dict[JobKey, Requested]
    local: set[str]  # rules Snakemake ran on the submitting host
    total: int | None  # the "total" of the job stats


BLOCK = re.compile(r"^(local)?rule (\w+):\n((?:    .*\n)+)", re.MULTILINE)
SUBMITTED = re.compile(r"^Job (\d+) has been submitted with SLURM jobid (\d+) \(log: (.+)\)\.$", re.MULTILINE)


def _fields(text: str) -> dict[str, str]:
    return dict(part.split("=", 1) for part in text.split(", ") if "=" in part)


def parse_log(log: str) -> Run:
    """What Snakemake says it submitted: each job's rule, wildcards and resources, and its SLURM id."""
    by_jobid: dict[str, JobKey] = {}
    requested: dict[JobKey, Requested] = {}
    local = set()
    for match in BLOCK.finditer(log):
        lines = dict(line.strip().split(": ", 1) for line in match.group(3).splitlines() if ": " in line)
        if match.group(1):
            local.add(match.group(2))
            continue
        key = (match.group(2), tuple(sorted(_fields(lines.get("wildcards", "")).items())))
        resources = _fields(lines["resources"])
        requested[key] = Requested(int(lines.get("threads", 1)), int(resources["mem_mb"]), int(resources["runtime"]),
                                   resources["slurm_partition"])
        by_jobid[lines["jobid"]] = key
    submitted = SUBMITTED.findall(log)
    jobs = {slurm: by_jobid[jobid] for jobid, slurm, _ in submitted}
    logs = {slurm: Path(path) for _, slurm, path in submitted}
    run_id = re.search(r"^SLURM run ID: (\S+)", log, re.MULTILINE)
    total = re.search(r"^total\s+(\d+)$", log, re.MULTILINE)
    assert run_id, log[-3000:]
    return Run(log, run_id.group(1), jobs, logs, requested, local, int(total.group(1)) if total else None)


def finished_before_cancel(slurm_study, job: str) -> bool:
    """A job of run 1 that Ctrl-C cancelled in its last moments, after its Snakemake had finished the rule
    (its outputs complete, as every stage writes atomically): run 2 rightly does not repeat it."""
    log = slurm_study.first.logs.get(job)
    return log is not None and log.exists() and "steps (100%) done" in log.read_text(errors="replace")


def sacct(workdir: Path, since: str) -> list[dict[str, str]]:
    """The SLURM jobs run in ``workdir``, as the accounting database has them."""
    fields = ["JobIDRaw", "JobName", "State", "ReqCPUS", "ReqMem", "Timelimit", "Partition", "WorkDir"]
    result = _run("sacct", "-X", "-P", "-n", "-S", since, "-o", ",".join(f"{name}%300" for name in fields))
    assert result.returncode == 0, result.stderr
    rows = [dict(zip(fields, line.split("|"))) for line in result.stdout.splitlines() if line]
    return [row for row in rows if row["WorkDir"] == str(workdir)]


def _minutes(limit: str) -> int:
    days, _, clock = limit.rpartition("-")
    hours, minutes, seconds = (int(part) for part in clock.split(":"))
    return int(days or 0) * 1440 + hours * 60 + minutes + (seconds > 0)


# --------------------------------------------------------------------------- the study
@dataclass
class Snakemake:
    process: subprocess.Popen
    log_path: Path

    @classmethod
    def start(cls, workdir: Path, *extra: str) -> Snakemake:
        command = [sys.executable, "-m", "snakemake", "--snakefile", str(SNAKEFILE), "--workflow-profile",
                   str(PROFILE), "--configfile", str(TINY), *EXTRA, *extra]
        env = snakemake_env()
        # the jobs run this checkout's code (the plugin submits with sbatch --export=ALL)
        env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
        log_path = workdir / f"snakemake-{len(list(workdir.glob('snakemake-*.log'))) + 1}.log"
        with open(log_path, "w") as log:
            # its own session, as in a terminal: Ctrl-C (SIGINT to the group) reaches Snakemake only;
            # SIGINT at its default, whether or not this test run was started in the background
            process = subprocess.Popen(command, cwd=workdir, env=env, stdout=log, stderr=subprocess.STDOUT,
                                       start_new_session=True, preexec_fn=default_interrupt)
        return cls(process, log_path)

    def log(self) -> str:
        return self.log_path.read_text()

    def interrupt(self) -> int:
        """Ctrl-C: Snakemake cancels the SLURM jobs it has queued or running, and exits."""
        os.killpg(self.process.pid, signal.SIGINT)
        return self.process.wait(timeout=300)

    def finish(self, timeout: float = WAIT) -> int:
        try:
            return self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.interrupt()
            raise AssertionError(f"snakemake did not finish in {timeout} s:\n{self.log()[-4000:]}")

    def kill(self) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()


def _queue(workdir: Path) -> list[tuple[str, str, str]]:
    """This study's queued or running SLURM jobs: id, state, comment (the plugin's rule_<rule>_wildcards_...)."""
    lines = _run("squeue", "-h", "-o", "%i|%T|%k|%Z").stdout.splitlines()
    return [(job, state, comment) for job, state, comment, folder in (line.split("|") for line in lines)
            if folder == str(workdir)]


def _running_victim(workdir: Path) -> str | None:
    """The SLURM id of the reference simulation, once it runs and has logged its first frame."""
    for job, state, comment in _queue(workdir):
        if state == "RUNNING" and comment == "rule_simulate_wildcards_base_high_1":
            log = workdir / VICTIM_LOG
            if log.exists() and "frame 1/" in log.read_text():
                return job
    return None


def _wait(condition, what: str, timeout: float, poll: float = 0.5):
    deadline = time.monotonic() + timeout
    while not (value := condition()):
        assert time.monotonic() < deadline, f"{what}: not within {timeout} s"
        time.sleep(poll)
    return value


@dataclass
class SlurmStudy:
    workdir: Path
    first: Run
    second: Run
    victim: str  # the cancelled SLURM job's id
    noticed: bool  # whether Snakemake saw the cancelled job fail (see below)
    after_first: dict  # what run 1 left: the victim's output, queued jobs, incomplete markers
    accounting: list[dict[str, str]]
    seconds: float
    incomplete_after_second: list[str]  # outputs still marked incomplete after the rerun


@pytest.fixture(scope="module")
def slurm_study(slurm_cluster, tmp_path_factory) -> SlurmStudy:
    threads = load_config(TINY)["study"]["threads"]
    assert threads <= slurm_cluster["cpus"], (
        f"the tiny study's stages ask for {threads} CPUs, the partition's nodes have {slurm_cluster['cpus']}: "
        "their jobs would never run")
    workdir = tmp_path_factory.mktemp("slurm")
    since = (datetime.now() - timedelta(minutes=1)).strftime("%Y-%m-%dT%H:%M:%S")
    started = time.monotonic()
    run = None
    try:
        # 1. The study, until the reference simulation runs; scancel that SLURM job.
        run = Snakemake.start(workdir, "--retries", "0")

        def victim_running():
            assert run.process.poll() is None, f"snakemake ended early:\n{run.log()[-4000:]}"
            return _running_victim(workdir)

        victim = _wait(victim_running, "the reference simulation running on the cluster", WAIT, poll=0.2)
        cancelled = _run("scancel", victim)
        assert cancelled.returncode == 0, cancelled.stderr
        _wait(lambda: any(row["JobIDRaw"] == victim and row["State"].startswith("CANCELLED")
                          for row in sacct(workdir, since)), "sacct reporting the cancelled job", 120)
        # Snakemake should now report the job as failed. snakemake-executor-plugin-slurm 2.8.0 does
        # not: sacct says "CANCELLED by <uid>", which it does not take for a final state, and it
        # waits for the job forever. Give it several status checks; then do what its user does
        # either way (a failed job, or a run that hangs): Ctrl-C, and run the command again.
        try:
            _wait(lambda: "Error in rule simulate" in run.log(), "", 60, poll=1)
            noticed = True
        except AssertionError:
            noticed = False
        code = run.interrupt()
        assert code != 0, "the run went on as if its cancelled job had succeeded:\n" + run.log()[-4000:]
        first = parse_log(run.log())
        time.sleep(2)
        after_first = {
            "victim output": (workdir / VICTIM_OUTPUT).exists(),
            "queued": [job for job in _queue(workdir) if job[1] in {"PENDING", "RUNNING"}],
            # outputs marked incomplete, for the record: whether the victim's marker survives depends on
            # whether the job's own Snakemake removed it before SLURM's SIGKILL (markers: base64 of the path)
            "incomplete": {base64.b64decode(marker.name).decode()
                           for marker in (workdir / ".snakemake" / "incomplete").glob("*")},
        }

        # 2. The same command again (the profile sets --rerun-incomplete): the documented recovery.
        run = Snakemake.start(workdir)
        code = run.finish()
        assert code == 0, "the rerun failed:\n" + run.log()[-6000:]
        second = parse_log(run.log())
        incomplete_after_second = list((workdir / ".snakemake" / "incomplete").glob("*"))
    finally:
        if run is not None:
            run.kill()
        for job, _, _ in _queue(workdir):  # whatever this test left queued: its own jobs only
            _run("scancel", job)
    seconds = time.monotonic() - started

    def settled():  # the database hears of a job's end a moment after it ends
        rows = sacct(workdir, since)
        return rows if all(row["State"].split()[0] in FINAL_STATES for row in rows) else None

    accounting = _wait(settled, "sacct showing every job of the study finished", 120, poll=2)
    print(f"\nthe tiny study through SLURM (with the cancelled job and the rerun): {seconds:.0f} s, "
          f"{len(accounting)} SLURM jobs; Snakemake {'saw' if noticed else 'did not see'} the cancelled job fail")
    return SlurmStudy(workdir, first, second, victim, noticed, after_first, accounting, seconds,
                      [base64.b64decode(marker.name).decode() for marker in incomplete_after_second])


# --------------------------------------------------------------------------- the checks
def test_every_job_ran_through_slurm_with_the_resources_it_asked_for(slurm_study):
    first, second = slurm_study.first, slurm_study.second
    assert first.total is not None, "the first run printed no job stats"
    # the study's DAG (its `all` target aside, which has no command and never leaves Snakemake)
    assert first.local <= {"all"} and second.local <= {"all"}, (first.local, second.local)
    expected_jobs = first.total - 1

    runs = {first.run_id: first, second.run_id: second}
    by_state: dict[str, list[JobKey]] = {}
    for row in slurm_study.accounting:
        assert row["JobName"] in runs, f"a SLURM job in the study's folder that neither run submitted: {row}"
        run = runs[row["JobName"]]
        key = run.jobs[row["JobIDRaw"]]
        wanted = run.requested[key]
        assert int(row["ReqCPUS"]) == wanted.threads, (key, row)
        assert row["ReqMem"] == f"{wanted.mem_mb}M", (key, row)
        assert _minutes(row["Timelimit"]) == wanted.runtime, (key, row)
        assert row["Partition"] == wanted.partition == PARTITION, (key, row)
        by_state.setdefault(row["State"].split()[0], []).append(key)

    completed, cancelled = by_state.pop("COMPLETED", []), by_state.pop("CANCELLED", [])
    assert not by_state, f"SLURM jobs that neither completed nor were cancelled: {by_state}"
    assert VICTIM in cancelled, cancelled
    assert len(completed) == len(set(completed)), "a job completed twice"
    # the cancelled jobs that run 2 did not repeat finished their rule inside SLURM before the cancel
    not_repeated = {job for job, row in runs_rows(slurm_study, first).items()
                    if row["State"].startswith("CANCELLED") and first.jobs[job] not in set(completed)}
    for job in not_repeated:
        assert first.jobs[job] != VICTIM and finished_before_cancel(slurm_study, job), (
            f"SLURM job {job} ({first.jobs[job]}) was cancelled and never run again")
    done = set(completed) | {first.jobs[job] for job in not_repeated}
    assert len(done) == expected_jobs, f"{len(done)} jobs done in SLURM for a study of {expected_jobs} jobs"
    # every job Snakemake reported as submitted is one of them: none ran anywhere else
    assert set(first.jobs.values()) | set(second.jobs.values()) == done

    # the stages' threads reach SLURM as they are in the config (not capped by a core count)
    config = load_config(TINY)
    granted = {key: row for row in slurm_study.accounting for key in [runs[row["JobName"]].jobs[row["JobIDRaw"]]]}
    for key, row in granted.items():
        if key[0] in {"simulate", "deform_field", "deform_pca", "deform_transfer"}:
            assert int(row["ReqCPUS"]) == config["study"]["threads"], (key, row)
        if key[0] == "metrics":
            assert int(row["ReqCPUS"]) == config["study"]["metrics_threads"], (key, row)


def runs_rows(slurm_study, run: Run) -> dict[str, dict[str, str]]:
    return {row["JobIDRaw"]: row for row in slurm_study.accounting if row["JobName"] == run.run_id}


def test_tables_equal_those_of_a_local_run(slurm_study, request):
    # the session's local run, asked for only now: a skipped SLURM test does not pay for it
    tiny_study = request.getfixturevalue("tiny_study")
    tables = assert_same_tables(slurm_study.workdir / "results" / "tiny", tiny_study / "results" / "tiny")
    assert Path("tables/summary.csv") in tables and Path("tables/table1.csv") in tables
    assert sum(1 for path in tables if path.parts[0] == "metrics") >= 8


def test_cancelled_job_is_rerun_cleanly(slurm_study):
    first, second, after_first = slurm_study.first, slurm_study.second, slurm_study.after_first
    rows = {row["JobIDRaw"]: row for row in slurm_study.accounting}
    assert first.jobs[slurm_study.victim] == VICTIM
    assert rows[slurm_study.victim]["State"].startswith("CANCELLED"), rows[slurm_study.victim]
    assert not after_first["victim output"], "the cancelled simulation left its output"
    assert not after_first["queued"], f"Ctrl-C left SLURM jobs of the run queued or running: {after_first['queued']}"
    # every cancelled job (the victim, and those Ctrl-C cancelled) was run 1's, and run 2 ran it again
    # (unless it had finished its rule before the cancel: see finished_before_cancel)
    assert all(rows[job]["JobName"] == first.run_id for job, row in rows.items() if row["State"].startswith("CANCELLED"))
    cancelled = {first.jobs[job] for job, row in rows.items()
                 if row["State"].startswith("CANCELLED") and not finished_before_cancel(slurm_study, job)}
    assert VICTIM in cancelled
    rerun = {key: job for job, key in second.jobs.items()}
    assert cancelled <= set(rerun), cancelled - set(rerun)
    assert all(rows[rerun[key]]["State"] == "COMPLETED" for key in cancelled)
    # and nothing that run 1 had completed
    done_first = {first.jobs[job] for job, row in rows.items()
                  if row["JobName"] == first.run_id and row["State"] == "COMPLETED"}
    assert done_first, "the first run completed no job before it stopped"
    assert not done_first & set(second.jobs.values()), f"the rerun repeated finished jobs: {done_first & set(rerun)}"
    assert (slurm_study.workdir / VICTIM_OUTPUT).stat().st_size > 0
    assert not slurm_study.incomplete_after_second, f"still marked incomplete: {slurm_study.incomplete_after_second}"
