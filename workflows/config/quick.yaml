# The default study: every method on two deformed terrains (the paper's new bend, and a channel
# that bends back toward its emitter), on 2 cores in about 20 minutes.
study:
  name: quick
  seed: 1
  threads: 2
terrain:
  length: 3.0
  width: 2.4
  channel_width: 0.36
  channel_depth: 0.16
  meander_amplitude: 0.2
  meander_wavelength: 2.4
  meander_phase: 1.5708   # the channel enters parallel to x, so strong meanders keep the inlet inside
  slope: 0.03
  emitter: {s: 0.15, width_fraction: 0.8, height: 0.1}
deformations:
  bend:          # the paper's case: the same river with a changed meander and a new bend
    strength: 1.0
    change: {meander_amplitude: 0.12}
    add_bends: [{center: 1.6, spread: 0.25, amplitude: 0.15}]
  bendback:      # beyond the paper: the channel bends back toward the emitter (A 0.2 -> 0.9), so
    strength: 1.0  # straight-line grouping mixes distant reaches; steeper so the water keeps moving
    change: {meander_amplitude: 0.7, slope: 0.05}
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
  table: workflows/config/sweeps/quick.tsv
  methods: [A, B, B-flow, C]   # the corrected variants at the base points only: quick's 20 minutes
