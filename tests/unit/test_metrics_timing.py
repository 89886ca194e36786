"""Snakemake benchmark files -> stage costs and speed-ups."""

import math

import pytest

from riverstudy.metrics import timing

HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"


def _bench(path, *rows):
    path.write_text(HEADER + "".join(f"{s:.2f}\t0:00:{int(s):02d}\t{rss}\t100\t1\t1\t0\t0\t50\t{s}\n" for s, rss in rows))
    return path


def test_read_benchmark_averages_repeats_and_takes_peak_memory(tmp_path):
    cost = timing.read_benchmark(_bench(tmp_path / "a.tsv", (10.0, 200.5), (14.0, 180.0)))
    assert cost.wall_time == pytest.approx(12.0)
    assert cost.max_rss == pytest.approx(200.5)


def test_fast_job_without_memory_sample(tmp_path):
    cost = timing.read_benchmark(_bench(tmp_path / "a.tsv", (0.2, "NA")))
    assert cost.wall_time == pytest.approx(0.2)
    assert math.isnan(cost.max_rss)


def test_combined_cost_sums_time_and_keeps_largest_peak(tmp_path):
    a = _bench(tmp_path / "target.tsv", (30.0, 500.0))
    b = _bench(tmp_path / "fit.tsv", (4.0, "NA"))
    c = _bench(tmp_path / "gt.tsv", (124.0, 900.0))
    cost = timing.combined_cost([a, b])
    assert cost.wall_time == pytest.approx(34.0)
    assert cost.max_rss == pytest.approx(500.0)
    assert len(cost.sources) == 2
    assert timing.speedup(timing.read_benchmark(c).wall_time, cost.wall_time) == pytest.approx(124.0 / 34.0)
    assert math.isnan(timing.speedup(124.0, 0.0))


def test_bad_benchmark_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        timing.read_benchmark(tmp_path / "missing.tsv")
    bad = tmp_path / "bad.tsv"
    bad.write_text("wall\tmem\n1\t2\n")
    with pytest.raises(ValueError, match="no 's' column"):
        timing.read_benchmark(bad)
    empty = tmp_path / "empty.tsv"
    empty.write_text(HEADER)
    with pytest.raises(ValueError, match="no rows"):
        timing.read_benchmark(empty)
