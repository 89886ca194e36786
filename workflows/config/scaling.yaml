# The scaling study: quick.yaml's river and its deformation 'bend' with the high-resolution radius at six
# levels (7.5 mm is quick's own; 2.5 mm is the finest run on 2 cores: its three high-res runs and the
# comparisons with its truth are most of the study's time), every method and baseline at each, every level's ground truth
# against the finest's, and the cost model fitted to it all (tables/scaling.csv, convergence.csv,
# cost_fit.csv, crossover.csv; the report's "Scaling" section):
#   snakemake --cores all --configfile workflows/config/scaling.yaml
# The finer cluster levels (1.8 and 1.25 mm) run through the SLURM profile with the overlay scaling-cluster.yaml:
#   snakemake --workflow-profile workflows/profiles/slurm \
#             --configfile workflows/config/scaling.yaml workflows/config/scaling-cluster.yaml
# Keep the river, deformations and simulation in step with quick.yaml: the 7.5 mm level is quick's
# study, so the two must agree for the scaling study to say whether quick's verdict holds.
study:
  name: scaling
  seed: 1
  threads: 1     # one thread per job, two jobs side by side: 1.25-1.27x the river runs per hour of one 2-thread run
                 # at a time (benchmarks/README.md, "One run per core"); every job's times are then 1-thread times
terrain:
  length: 3.0
  width: 2.4
  channel_width: 0.36
  channel_depth: 0.16
  meander_amplitude: 0.2
  meander_wavelength: 2.4
  meander_phase: 1.5708
  slope: 0.03
  emitter: {s: 0.15, width_fraction: 0.8, height: 0.1}
deformations:    # the paper's case only: the finest level's high-res runs dominate the cost, and
  bend:           # each deformation family adds two of them per level (quick's bendback is not re-run)
    strength: 1.0
    change: {meander_amplitude: 0.12}
    add_bends: [{center: 1.6, spread: 0.25, amplitude: 0.15}]
simulation:
  resolutions: {low: 0.015, medium: 0.011, high: 0.0075}
  frames: 63
  frame_rate: 30
  spinup: 1.0
method_c:
  plan_stride: 6   # a transport plan every 6th frame: on 63 frames as accurate as every 3rd, for half the plans (benchmarks/README.md)
  time_sigma: 6    # the maps' fit in time as wide as the plans' spacing: no kink at the plan frames (benchmarks/README.md)
  cell: 1.5        # transport bins of 1.5 target spacings, one per map node (map_cells 1): the transport 3-5x cheaper (bend 4.7x, bendback 2.9x), the map's lattice finer (benchmarks/README.md, "Method C's cost")
  map_cells: 1
  path_sigma: 1.5  # one bin per map node leaves the plan's dither unaveraged: a wider fit along the paths keeps the flicker at cell 1's
  map_tolerance: 0.0001  # the map solved to 1e-4, far below the plan's dither, for fewer cg iterations
sweeps:
  table: null    # the one-at-a-time sweeps are quick's; here the levels are the sweep
scaling:
  levels: [0.01, 0.0075, 0.006, 0.005, 0.00375, 0.0025]   # six: the cost model fixed + a*N^b needs at least four points
  cluster_levels: [0.0018, 0.00125]   # tables/projected_levels.csv: their cost by the fitted model
  speedup_targets: {A: 100, B: 10}
  projection_counts: [1000000, 10000000]
docs:            # `snakemake --cores all --configfile workflows/config/scaling.yaml docs`: its own page and README block
  page: docs/scaling-results.md
  figures: docs/figures/scaling
  readme_block: scaling-summary
  summary_template: paper/scaling-summary.md.j2
