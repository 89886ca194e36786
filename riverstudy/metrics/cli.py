"""Compare a candidate particle sequence with the ground truth on the same terrain, frame by frame.

Writes a tidy comparison table (``--out``; columns label, terrain, frame, time, metric, value,
unit; sequence-level rows have frame -1) and the frame-averaged width/depth profile per s-bin
(``--profile``, default ``<out stem>_profile.csv`` beside ``--out``). Both CSVs start with
``# key: value`` provenance lines (read with ``pandas.read_csv(path, comment="#")``).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
from pathlib import Path

from threadpoolctl import threadpool_limits

from riverstudy.io.atomic import atomic_outputs
from riverstudy.io.json_files import read_json_object
from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.io.tables import check_name, write_table
from riverstudy.metrics.compare import MetricSettings, compare_sequences, volume_change_stats
from riverstudy.metrics.density import CandidateDensity
from riverstudy.metrics.truth_digest import TruthDigest
from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config
from riverstudy.terrain.generate import load_terrain, stored_terrain_name

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--candidate", required=True, type=INPUT, help="candidate particle sequence (H5Part)")
    parser.add_argument("--truth", required=True, type=INPUT, help="ground-truth particle sequence on the same terrain (H5Part)")
    parser.add_argument("--terrain", required=True, type=INPUT, help="terrain HDF5 file both sequences live on")
    parser.add_argument("--label", required=True, help="name of the candidate in the tables (unique per study, e.g. bend/A)")
    parser.add_argument("--terrain-name", help="terrain name in the tables (default: the terrain file's terrain_name)")
    parser.add_argument("--out", required=True, type=OUTPUT, help="comparison table (CSV)")
    parser.add_argument("--profile", type=OUTPUT.derived(lambda args: str(default_profile_path(args.out))),
                        help="width profile table (CSV); default <out stem>_profile.csv")
    parser.add_argument("--method-diagnostics", type=INPUT,
                        help="the method's diagnostics JSON; its 'volume_change' entry is reported")
    parser.add_argument("--truth-digest", type=INPUT,
                        help="the truth's digest (riverstudy digest-truth): its own measures are read, not computed "
                             "again (with --no-motion)")
    parser.add_argument("--no-density", action="store_true", help="skip the SPH density statistics")
    parser.add_argument("--no-motion", action="store_true",
                        help="skip the motion, mass and flicker metrics (metrics.motion: velocity, kinetic energy, "
                             "volume along the river, sliced Wasserstein, flicker) and the momentum deposit they need; "
                             "the shape, occupancy and width rows are unchanged")


def _volume_change(path: str | None) -> dict[str, float] | None:
    if not path:
        return None
    return volume_change_stats(read_json_object(path, "method diagnostics"), source=path)


def default_profile_path(out: str) -> Path:
    out = Path(out)
    return out.with_name(f"{out.stem}_profile.csv")


def run(args: argparse.Namespace) -> None:
    if args.truth_digest and not args.no_motion:
        raise ValueError(f"--truth-digest {args.truth_digest}: a digest holds none of the motion metrics' inputs; "
                         "give --no-motion with it, or leave it out")
    config = load_stage_config(args)
    label = check_name("--label", args.label)
    terrain = load_terrain(args.terrain)
    terrain_name = check_name("--terrain-name", args.terrain_name or stored_terrain_name(args.terrain))
    volume_change = _volume_change(args.method_diagnostics)
    settings = MetricSettings.from_config(config, workers=config["study"]["threads"] if not args.threads else args.threads)
    profile_path = Path(args.profile) if args.profile else default_profile_path(args.out)
    # The sliced Wasserstein projections are BLAS products, and OpenBLAS starts a thread per core whatever
    # --threads says: beside the study's other jobs its waiting threads spin (measured on a quick job:
    # 0.7-2 s of CPU of 6-7 s, benchmarks/README.md). Limited to the job's threads; the values are the same.
    with threadpool_limits(limits=settings.workers, user_api="blas"), \
            ParticleSequenceReader(args.candidate) as candidate, ParticleSequenceReader(args.truth) as truth:
        density = None
        if not args.no_density:
            density = CandidateDensity.from_config(terrain, candidate.particle_radius, config)
        with contextlib.ExitStack() as stack:
            digest = stack.enter_context(TruthDigest(args.truth_digest)) if args.truth_digest else None
            comparison = compare_sequences(candidate, truth, terrain, settings, label, terrain_name,
                                           density=density, volume_change=volume_change,
                                           motion_metrics=not args.no_motion, truth_digest=digest)
    provenance = dict(stage="metrics", label=label, terrain_name=terrain_name, candidate=str(args.candidate),
                      truth=str(args.truth), terrain=str(args.terrain), config_file=str(args.config),
                      method_diagnostics=str(args.method_diagnostics or ""), spacing_m=comparison.spacing,
                      density_metrics=not args.no_density, motion_metrics=not args.no_motion,
                      truth_digest=str(args.truth_digest or ""))
    with atomic_outputs(args.out, profile_path) as (out, profile):
        write_table(out, comparison.table, config, table_kind="comparison", **provenance)
        write_table(profile, comparison.profile, config, table_kind="width_profile", **provenance)
    log.info("%s: %d rows -> %s, profile -> %s", label, len(comparison.table), args.out, profile_path)
