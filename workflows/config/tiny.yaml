# For tests: the whole study in well under a minute after Numba's first compile.
study:
  name: tiny
  seed: 1
  threads: 2
terrain:
  length: 1.2
  width: 0.8
  grid_spacing: 0.02
  channel_width: 0.24
  channel_depth: 0.1
  meander_amplitude: 0.08
  meander_wavelength: 1.2
  emitter: {s: 0.1, width_fraction: 0.9, height: 0.09}
  outlet_margin: 0.1
deformations:
  bend:
    strength: 1.0
    change: {meander_amplitude: 0.05}
    add_bends: [{center: 0.7, spread: 0.12, amplitude: 0.06}]
simulation:
  resolutions: {low: 0.016, medium: 0.012, high: 0.008}
  frames: 6
  frame_rate: 20
  spinup: 0.4
method_a:
  lattice_spacing: 0.04
  correspondences: 500
method_b:
  groups: 6
metrics:
  voxel_size: 0.02
  s_bins: 8
sweeps:
  table: workflows/config/sweeps/tiny.tsv
  methods: [A, B]
