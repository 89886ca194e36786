# The paper-scale reproduction: a 5 m river (quick: 3 m) at r = 8 mm, about twice the particles of quick.
study:
  name: paper
  seed: 1
  threads: 2
terrain:
  length: 5.0
  width: 2.4
  grid_spacing: 0.015
  channel_width: 0.5
  channel_depth: 0.2
  meander_amplitude: 0.3
  meander_wavelength: 3.2
  slope: 0.03
  emitter: {s: 0.2, width_fraction: 0.8, height: 0.12}
  outlet_margin: 0.2
deformations:
  bend:
    strength: 1.0
    change: {meander_amplitude: 0.18}
    add_bends: [{center: 2.6, spread: 0.35, amplitude: 0.25}]
simulation:
  resolutions: {low: 0.02, medium: 0.013, high: 0.008}
  frames: 63
  frame_rate: 24
  spinup: 1.5
method_a:
  lattice_spacing: 0.03
  correspondences: 8000
method_b:
  groups: 24
metrics:
  voxel_size: 0.016
  s_bins: 40
