"""``riverstudy <stage> ...``: one subcommand per workflow stage, each called by one rule.

Each stage module exposes ``configure(parser)`` and ``run(args)``; this file only lists
them, so the command reads like the workflow's table of contents.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from riverstudy import interrupts
from riverstudy.config import ConfigError
from riverstudy.stage import StageError, check_stage_paths

# (subcommand, module, one-line help) in data-flow order
STAGES = [
    ("terrain", "riverstudy.terrain.cli", "generate a base or deformed river terrain (+ mesh)"),
    ("terrain-import", "riverstudy.terrain.cli_import", "a user's terrain from a height map and a centerline CSV"),
    ("render-terrain", "riverstudy.viz.cli_terrain", "render a terrain off-screen to PNG"),
    ("simulate", "riverstudy.sph.cli", "DFSPH river simulation on a terrain (reference, ground truth, target)"),
    ("scene", "riverstudy.sph.cli_scene", "DFSPH validation scene: hydrostatic tank or dam break"),
    ("deform-field", "riverstudy.deform.field.cli", "method A: deform stored particles with a terrain vector field"),
    ("deform-pca", "riverstudy.deform.pca.cli", "method B: fit the reference to a low-res target by per-group PCA"),
    ("deform-transfer", "riverstudy.deform.transfer.cli",
     "method C: carry the reference onto the low-res target mass for mass (optimal transport, smooth map)"),
    ("correct", "riverstudy.deform.correction.cli", "incompressibility correction of a deformed sequence (A+, B+)"),
    ("digest-truth", "riverstudy.metrics.cli_digest", "a ground truth's own per-frame measures, read by all its comparisons"),
    ("metrics", "riverstudy.metrics.cli", "compare a particle sequence with the ground truth (tidy CSV)"),
    ("summarize", "riverstudy.metrics.cli_summarize", "summarise comparisons, noise floors and costs of a study"),
    ("sweep-table", "riverstudy.report.sweep", "collect sweep-point summaries into one table with breakdown reasons"),
    ("scaling-table", "riverstudy.report.scaling", "the scaling study's tables: levels, convergence, cost model, crossovers"),
    ("table1", "riverstudy.report.cli_table1", "the paper's Table 1: our times and speed-ups next to the paper's"),
    ("figure-scenes", "riverstudy.viz.cli_scenes", "Figures 6 and 7: terrains, reference, target and results rendered"),
    ("figure-groups", "riverstudy.viz.cli_groups", "Figure 5 style: method B's groups, cross-section axes, scales, det(S)"),
    ("figure-accuracy", "riverstudy.viz.cli_accuracy", "speed vs accuracy (noise-floor multiples) with the Pareto front"),
    ("figure-width", "riverstudy.viz.cli_width", "width and depth ratio profiles along the channel, per label"),
    ("figure-sweep", "riverstudy.viz.cli_sweep", "error and wall time of each method against each swept parameter"),
    ("figure-stability", "riverstudy.viz.cli_stability", "error against deformation strength, breakdowns marked"),
    ("figure-scaling", "riverstudy.viz.cli_scaling", "the ground truth's convergence and speed-ups against particle count"),
    ("convert", "riverstudy.io.cli_convert", "convert a particle sequence between H5Part and per-frame .vtp/.ply files"),
    ("export", "riverstudy.io.cli_export", "export a particle sequence for Blender/Houdini: PLY points, USD cache, surface meshes"),
    ("report", "riverstudy.report.cli", "build the study write-up (paper/) from results into self-contained HTML"),
    ("report-pdf", "riverstudy.report.pdf", "print the study write-up's HTML to PDF (WeasyPrint, optional extra 'pdf')"),
    ("docs", "riverstudy.report.docs", "write docs/results.md, its figures and the README's summary from results"),
]


def build_parser(stage: str | None = None) -> argparse.ArgumentParser:
    """The command line; only the chosen stage's module is imported (start-up stays fast)."""
    parser = argparse.ArgumentParser(prog="riverstudy", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="stage", required=True, metavar="STAGE")
    for name, module_name, help_text in STAGES:
        if stage is not None and name != stage:
            sub.add_parser(name, help=help_text)
            continue
        module = importlib.import_module(module_name)
        stage_parser = sub.add_parser(name, help=help_text, description=(module.__doc__ or help_text).strip())
        module.configure(stage_parser)
        # _stage: the subcommand's name (a stage's own --stage option would overwrite args.stage)
        stage_parser.set_defaults(_run=module.run, _actions=stage_parser._actions, _stage=name)
    return parser


def _chosen_stage(argv: list[str]) -> str | None:
    names = {name for name, _, _ in STAGES}
    chosen = [arg for arg in argv if arg in names]
    return chosen[0] if chosen else ""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_chosen_stage(argv))
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
        stream=sys.stderr,
    )
    # SIGTERM (what schedulers send) ends a stage as Ctrl-C does: temporaries removed, one line, 128 + signal
    with interrupts.handled():
        try:
            check_stage_paths(args._actions, args)
            args._run(args)
        except (ConfigError, StageError, ValueError, FileNotFoundError, OSError) as err:
            print(f"riverstudy {args._stage}: error: {err}", file=sys.stderr)
            return 2
        except MemoryError:
            print(f"riverstudy {args._stage}: error: out of memory (MemoryError); lower the sizes the config sets "
                  "(frames, groups, lattice or voxel counts), or study.memory_budget_mb below what this machine has "
                  "so that the stage refuses before allocating", file=sys.stderr)
            return 2
        except interrupts.Interrupted as interrupt:
            print(f"riverstudy {args._stage}: error: {interrupt}; unfinished outputs were discarded",
                  file=sys.stderr)
            return 128 + interrupt.signum
    return 0


if __name__ == "__main__":
    sys.exit(main())
