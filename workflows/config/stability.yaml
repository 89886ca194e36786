# The stability map with its onsets bracketed (issue 18 item 7): an overlay on quick.yaml, run as
#   snakemake --cores all --configfile workflows/config/quick.yaml workflows/config/stability.yaml
# (Snakemake merges the two; this file alone is not a study). Strengths from 0 (the unchanged
# terrain: method A gives back the reference exactly) in steps fine enough below 0.5, where quick's
# sweep already finds every method broken by width and mean-flow IoU, that each onset has two
# holding points below it and two broken ones above; the medium-res re-simulation at every point
# is the second reference line. Each strength costs two high-res runs (truth and noise-floor seed),
# a low- and a medium-res run and the sweep's methods: far beyond quick's 20 minutes, so the fine
# points live here and quick keeps its own sweep table.
# bendback goes up to 1.1 only: from about 1.2 its channel's banks leave the domain (the terrain
# stage refuses 1.25: banks at y = +-1.255 m, domain +-1.2 m). The small strengths (bend 0.05,
# bendback 0.025 and 0.05) give the onsets at 0.05-0.1 two holding points below; bendback 1.05 and
# bend 2.5 a second point beside the largest strengths, where a breakdown at the top of the range
# would have only one broken point above it.
study:
  name: stability
sweeps:
  table: workflows/config/sweeps/stability.tsv
  medium_reference: true
  # B, B-flow, C and both re-simulations are above 4x the floor on width and water deficit already at
  # strength 0: judged against the floor they are 'broken on the unchanged terrain'. Against their own
  # error there, the map shows how far each may be deformed before it gets 4x worse than that.
  stability_baseline: unchanged
  # each strength has one seed pair of its own: its floor of a small error (the flicker ratio, a reach's
  # deficit) moved by more than 20x between strengths, so the re-simulations, which deform nothing,
  # 'broke down' at 0.025 and onsets came and went; the family's pairs together give a steady floor
  stability_floor: family
render:
  # the shape errors of quick's map beside what a viewer sees: motion, water along the river,
  # distribution and flicker (metrics.breakdown_errors, the criterion, stays quick's)
  stability_errors: [chamfer_x_floor, width_ratio_mad_x_floor, iou_time_averaged_error_x_floor,
                     velocity_error_x_floor, volume_deficit_max_x_floor, sliced_wasserstein_phase_x_floor,
                     flicker_acceleration_error_x_floor, worst_x_floor]
docs:            # `snakemake --cores all --configfile workflows/config/quick.yaml workflows/config/stability.yaml docs`
  page: docs/stability-results.md
  figures: docs/figures/stability
  readme_block: null
