"""Digest a ground truth once for all its comparisons: its occupied voxels, share outside the grid
and width profile per frame, and its time-averaged volume fraction (HDF5).

``riverstudy metrics --truth-digest FILE`` reads them instead of measuring the truth again, with the
same rows (comparisons without the motion metrics, ``--no-motion``). The digest is made for the deposit
reach of a candidate of ``--candidate-radius`` (default ``simulation.resolutions.low``, the coarsest set
a study compares); a comparison with another reach measures the truth itself.
"""

from __future__ import annotations

import argparse
import logging

from riverstudy.io.atomic import atomic_output
from riverstudy.io.hdf5 import hdf5_output
from riverstudy.io.particles import ParticleSequenceReader
from riverstudy.io.provenance import provenance_attrs
from riverstudy.metrics.compare import MetricSettings
from riverstudy.metrics.truth_digest import write_truth_digest
from riverstudy.stage import INPUT, OUTPUT, add_config_argument, load_stage_config
from riverstudy.terrain.generate import load_terrain

log = logging.getLogger(__name__)


def positive_radius(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"a particle radius must be a positive number of metres, got {text!r}")
    return value


def configure(parser: argparse.ArgumentParser) -> None:
    add_config_argument(parser)
    parser.add_argument("--truth", required=True, type=INPUT, help="ground-truth particle sequence (H5Part)")
    parser.add_argument("--terrain", required=True, type=INPUT, help="terrain HDF5 file of the truth")
    parser.add_argument("--candidate-radius", type=positive_radius,
                        help="particle radius [m] of the candidates whose deposit reach the digest uses "
                             "(default: simulation.resolutions.low)")
    parser.add_argument("--out", required=True, type=OUTPUT, help="the digest (HDF5)")


def run(args: argparse.Namespace) -> None:
    config = load_stage_config(args)
    terrain = load_terrain(args.terrain)
    settings = MetricSettings.from_config(config)
    radius = args.candidate_radius or float(config["simulation"]["resolutions"]["low"])
    attrs = provenance_attrs(config, None, stage="digest-truth", truth=str(args.truth), terrain=str(args.terrain))
    with ParticleSequenceReader(args.truth) as truth, atomic_output(args.out) as tmp, hdf5_output(tmp) as handle:
        write_truth_digest(handle, truth, terrain, settings, radius, attrs)
    log.info("truth digest -> %s", args.out)
