"""How long a whole Snakemake run took, and how well it kept the cores busy, from its own log.

Snakemake writes every run's log to `.snakemake/log/<start>.snakemake.log`: a timestamp and a
block (rule, jobid, threads, wildcards) when a job starts, a timestamp and `Finished jobid: N`
when it ends. This script reads one such log and prints the makespan (first job start to last
job end), the jobs per rule with their summed wall time and thread-seconds, the share of the
cores' time the jobs held (threads x wall over cores x makespan), and the time with fewer jobs
running than cores could take.

    python benchmarks/study_makespan.py .snakemake/log/2026-12-18T193007.194178.snakemake.log --cores 2

Timestamps have one-second resolution; a job of a few seconds is counted to the second.
"""

from __future__ import annotations

import argparse
import collections
import datetime as dt
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import machine_line  # noqa: E402

STAMP = re.compile(r"^\[(\w{3} \w{3} +\d+ \d\d:\d\d:\d\d \d{4})\]$")
RULE = re.compile(r"^(?:local)?rule (\w+):$")
JOBID = re.compile(r"^\s+jobid: (\d+)$")
THREADS = re.compile(r"^\s+threads: (\d+)$")
FINISHED = re.compile(r"^Finished jobid: (\d+) \(Rule: (\w+)\)$")


def parse(path: Path) -> dict[int, dict]:
    """jobid -> {rule, threads, start, end} of every job the log started and finished."""
    jobs: dict[int, dict] = {}
    stamp, current = None, None
    for line in path.read_text().splitlines():
        if match := STAMP.match(line):
            stamp = dt.datetime.strptime(match.group(1), "%a %b %d %H:%M:%S %Y")
            current = None
        elif (match := RULE.match(line)) and stamp is not None:
            current = {"rule": match.group(1), "threads": 1, "start": stamp, "end": None}
        elif current is not None and (match := JOBID.match(line)):
            jobs[int(match.group(1))] = current
        elif current is not None and (match := THREADS.match(line)):
            current["threads"] = int(match.group(1))
        elif (match := FINISHED.match(line)) and int(match.group(1)) in jobs:
            jobs[int(match.group(1))]["end"] = stamp
    return {jobid: job for jobid, job in jobs.items() if job["end"] is not None}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("log", type=Path, help="a .snakemake/log/*.snakemake.log file")
    parser.add_argument("--cores", type=int, required=True, help="the --cores the run was given")
    args = parser.parse_args()

    jobs = parse(args.log)
    if not jobs:
        sys.exit(f"{args.log}: no finished job in the log")
    start = min(job["start"] for job in jobs.values())
    end = max(job["end"] for job in jobs.values())
    makespan = (end - start).total_seconds()
    per_rule = collections.defaultdict(lambda: [0, 0.0, 0.0])
    for job in jobs.values():
        wall = (job["end"] - job["start"]).total_seconds()
        entry = per_rule[job["rule"]]
        entry[0] += 1
        entry[1] += wall
        entry[2] += wall * job["threads"]
    # the threads held at every second of the run, from the starts and ends
    events = collections.Counter()
    for job in jobs.values():
        events[job["start"]] += job["threads"]
        events[job["end"]] -= job["threads"]
    held, previous, short_seconds = 0, start, 0.0
    for moment in sorted(events):
        if held < args.cores:
            short_seconds += (moment - previous).total_seconds()
        held += events[moment]
        previous = moment
    busy = sum(entry[2] for entry in per_rule.values())
    print(machine_line())
    print(f"log {args.log}: {len(jobs)} finished jobs, {start:%Y-%m-%d %H:%M:%S} to {end:%H:%M:%S}")
    print(f"makespan {makespan:.0f} s ({makespan / 60:.1f} min) on {args.cores} cores")
    print(f"{'rule':24s} {'jobs':>5s} {'wall s':>9s} {'thread-s':>9s}")
    for rule, (count, wall, thread_seconds) in sorted(per_rule.items(), key=lambda item: -item[1][2]):
        print(f"{rule:24s} {count:5d} {wall:9.0f} {thread_seconds:9.0f}")
    print(f"jobs held {busy:.0f} thread-s of {args.cores * makespan:.0f} core-s: {busy / (args.cores * makespan):.0%}")
    print(f"fewer threads running than cores for {short_seconds:.0f} s ({short_seconds / max(makespan, 1):.0%} of the run)")


if __name__ == "__main__":
    main()
