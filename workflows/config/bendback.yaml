# A channel that bends back toward its emitter: where method B's straight-line grouping mixes
# distant reaches of the river and the flow-aligned variant B-flow (grouping by arc length s,
# channel cross-section frames) is meant to help. Tiny-sized so it runs in minutes.
#
# The centerline is y = 0.65 cos(2 pi x / 1.8) on the deformed terrain: from the emitter at a
# crest the river runs down to the trough and climbs back up, so along the climbing reach the
# straight-line distance from the emitter *decreases* with arc length (about a quarter of the
# channel; tested in tests/unit/test_pca_flow.py). The base terrain (amplitude 0.3) is still
# monotone, so the reference groups cleanly and only the target is mixed.
study:
  name: bendback
  seed: 1
  threads: 2
  methods: ["A", "B", "B-flow"]
terrain:
  length: 1.9
  width: 1.8
  grid_spacing: 0.02
  slope: 0.08               # steep enough that the water keeps moving along the sideways reaches
  channel_width: 0.18
  channel_depth: 0.08
  meander_amplitude: 0.3
  meander_wavelength: 1.8
  meander_phase: 1.5707963  # start on a crest: the emitter sits at the top of the first bend
  emitter: {s: 0.1, width_fraction: 0.6, height: 0.04}
  outlet_margin: 0.1
deformations:
  bendback:
    strength: 1.0
    change: {meander_amplitude: 0.35}   # 0.3 -> 0.65: tightest bend radius 1.4 half widths
simulation:
  resolutions: {low: 0.016, medium: 0.012, high: 0.008}
  frames: 6
  frame_rate: 20
  spinup: 0.2
method_a:
  lattice_spacing: 0.04
  correspondences: 500
method_b:
  groups: 12
metrics:
  voxel_size: 0.02
  s_bins: 12
