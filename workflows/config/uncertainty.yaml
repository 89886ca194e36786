# The uncertainty of every figure (issue 18 item 6): an overlay on quick.yaml, run as
#   snakemake --cores all --configfile workflows/config/quick.yaml workflows/config/uncertainty.yaml
# (Snakemake merges the two; this file alone is not a study). Five ground-truth seeds give ten
# noise-floor pairs per terrain (the floor is their median, its interval their spread); every
# method and baseline runs again from inputs of two more seeds (reference and target runs), so
# each label has three seeds of its own random inputs. Cost, on top of quick without its sweep:
# per deformed terrain three more high-res ground-truth runs and two low- and two medium-res
# runs, two more high-res reference runs on the base terrain, every method twice more and 46 more
# metrics jobs: about three times quick's simulations, well beyond its 20 minutes, so it is a
# config of its own and quick keeps one seed pair. The sweep is left out (every sweep point would
# need five high-res runs); the stability config brackets the onsets.
study:
  name: uncertainty
simulation:
  seeds:
    ground_truth: [1, 2, 3, 4, 5]
    replicates: [11, 12]
sweeps:
  table: null
render:
  accuracy_errors: [chamfer_x_floor, width_ratio_mad_x_floor, iou_time_averaged_error_x_floor,
                    velocity_error_x_floor, volume_deficit_max_x_floor, sliced_wasserstein_phase_x_floor,
                    flicker_acceleration_error_x_floor]
docs:            # `snakemake --cores all --configfile workflows/config/quick.yaml workflows/config/uncertainty.yaml docs`
  page: docs/uncertainty-results.md
  figures: docs/figures/uncertainty
  readme_block: uncertainty-summary
  summary_template: paper/uncertainty-summary.md.j2
