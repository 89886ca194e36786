$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  riverstudy study config. Every knob of the study lives here; code holds no study constants.
  Lengths in metres, times in seconds, SI units throughout; z is up, the river runs along +x.
  Every number must be finite (no .inf or .nan) unless its entry says allowNonFinite: true; counts
  have maxima far above any study, so that a typo fails here rather than as an exhausted memory.
type: object
additionalProperties: false
required: [study, terrain]
properties:

  study:
    type: object
    additionalProperties: false
    required: [name]
    properties:
      name: {type: string, minLength: 1, maxLength: 64, pattern: "^[A-Za-z0-9_][A-Za-z0-9_.-]*$", patternDescription: "letters, digits, '_', '.' and '-', starting with a letter, digit or '_' (a folder name: not '.' or '..')", description: "results land under results/<name>/"}
      seed: {type: integer, minimum: 0, maximum: 4294967295, default: 1, description: "base seed; every random choice derives from it"}
      threads: {type: integer, minimum: 1, maximum: 1024, default: 2, description: "Numba threads per job of the timed stages (simulations, methods, correction): each runs alone on its cores, so its wall time is its own"}
      metrics_threads: {type: integer, minimum: 1, maximum: 1024, default: 1, description: "threads per metrics job (not timed): on small frames one thread is faster, and single-thread jobs run side by side"}
      methods:
        type: array
        items: {enum: ["A", "B", "A+", "B+", "B-flow", "C", "C+"]}
        uniqueItems: true
        default: ["A", "B", "A+", "B+", "B-flow", "C", "C+"]
        description: "deformation methods and variants to run"
      baselines:
        type: array
        items: {enum: ["low", "medium"]}
        uniqueItems: true
        default: ["low", "medium"]
        description: "re-simulation baselines a user would pick instead of deforming"
      memory_budget_mb: {type: number, exclusiveMinimum: 0, maximum: 100000000, default: 8192, description: "a stage refuses (before allocating) what would need more memory than this, in MiB: the stored frames of a simulation, method B's groups, method A's lattice, the metrics' voxel grid; raise it on a machine with more"}
    default: {}

  terrain:
    type: object
    additionalProperties: false
    description: "the base terrain T0; deformations change these parameters"
    properties:
      length: {type: number, exclusiveMinimum: 0, default: 3.0, description: "domain extent along x"}
      width: {type: number, exclusiveMinimum: 0, default: 1.6, description: "domain extent along y, centred on y = 0"}
      grid_spacing: {type: number, exclusiveMinimum: 0, default: 0.02, description: "height-field grid spacing"}
      plain_height: {type: number, default: 0.4, description: "floodplain height at x = 0"}
      slope: {type: number, minimum: 0, maximum: 0.5, default: 0.03, description: "drop per metre along x"}
      channel_width: {type: number, exclusiveMinimum: 0, default: 0.36, description: "bank-to-bank width at the top"}
      channel_depth: {type: number, exclusiveMinimum: 0, default: 0.16}
      width_change: {type: number, minimum: -0.9, maximum: 2.0, default: 0.0, description: "relative width change from start to end of the channel"}
      flat_fraction: {type: number, minimum: 0, exclusiveMaximum: 1, default: 0.4, description: "fraction of the half width with a flat bed; the rest is the bank slope"}
      meander_amplitude: {type: number, default: 0.2}
      meander_wavelength: {type: number, exclusiveMinimum: 0, default: 2.4}
      meander_phase: {type: number, default: 0.0, description: "radians"}
      height_map:
        type: object
        additionalProperties: false
        dependentRequired: {heights: [centerline, halfwidth]}
        description: "a user's terrain instead of the procedural one (when 'heights' is given): a height map (.npy, 16-bit grayscale .png, GeoTIFF .tif through rasterio) or a height-field triangle mesh (.obj, .ply) and its channel centerline (CSV x,y); every other key of this section is then unused. Each deformation gives its own heights and centerline (deformations.<name>.height_map); relative paths are read from the folder Snakemake runs in"
        properties:
          heights: {type: string, minLength: 1, description: "height file: an array (heights[row j, column i] at origin + spacing * (i, j)), a GeoTIFF (rows flipped to run south to north), or a mesh with one height per (x, y), resampled on that grid linearly in its triangles"}
          centerline: {type: string, minLength: 1, description: "channel centerline CSV with columns x, y, in the flow direction"}
          spacing: {type: number, exclusiveMinimum: 0, description: "grid spacing in metres (x and y); required for .npy, .png and meshes, a GeoTIFF's pixel size otherwise"}
          origin: {type: array, items: {type: number}, minItems: 2, maxItems: 2, description: "position of the first sample (m); unset: [0, 0] for .npy and .png, the lower x and y bounds of a mesh, the centre of a GeoTIFF's south-west pixel"}
          fill: {enum: [error, nearest], default: error, description: "grid nodes without a height (cells a mesh does not cover, a GeoTIFF's nodata, NaN in a .npy): 'error' refuses the file, 'nearest' takes the height of the nearest node that has one"}
          scale: {type: number, exclusiveMinimum: 0, default: 1.0, description: "metres per height-map unit (for meshes: of z only)"}
          offset: {type: number, default: 0.0, description: "height (m) of the value 0"}
          halfwidth: {type: number, exclusiveMinimum: 0, description: "channel half width (m) on each side of the centerline"}
          emitter_s: {type: number, minimum: 0, default: 0.0, description: "arc length (m) of the inflow cross-section"}
          emitter_height: {type: number, minimum: 0, default: 0.05, description: "height (m) of the inflow cross-section above the bed"}
          outlet_margin: {type: number, minimum: 0, default: 0.0, description: "outflow this far (m) before the centerline's end"}
      bends:
        type: array
        default: []
        description: "extra Gaussian bends of the centerline: y += amplitude * exp(-((x - center) / spread)^2 / 2)"
        items:
          type: object
          additionalProperties: false
          required: [center, spread, amplitude]
          properties:
            center: {type: number}
            spread: {type: number, exclusiveMinimum: 0}
            amplitude: {type: number}
      offset:
        type: array
        items: {type: number}
        minItems: 3
        maxItems: 3
        default: [0.0, 0.0, 0.0]
        description: "rigid translation of the whole terrain"
      roughness:
        type: object
        additionalProperties: false
        default: {}
        properties:
          amplitude: {type: number, minimum: 0, default: 0.0}
          wavelength: {type: number, exclusiveMinimum: 0, default: 0.25}
          seed: {type: integer, minimum: 0, maximum: 4294967295, default: 0}
      emitter:
        type: object
        additionalProperties: false
        default: {}
        properties:
          s: {type: number, minimum: 0, default: 0.15, description: "arc length of the inflow cross-section"}
          width_fraction: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.5, description: "inflow width / channel width (only the part above the terrain emits)"}
          height: {type: number, exclusiveMinimum: 0, default: 0.06, description: "inflow height above the bed"}
      outlet_margin: {type: number, minimum: 0, default: 0.15, description: "outlet at s = L - outlet_margin; particles beyond are removed"}
    default: {}

  deformations:
    type: object
    description: "named deformed terrains T1: parameters = base + strength * change"
    default:
      bend: {strength: 1.0, change: {meander_amplitude: 0.12}, add_bends: [{center: 1.6, spread: 0.25, amplitude: 0.15}]}
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z0-9_-]+$", maxLength: 64}
    additionalProperties:
      type: object
      additionalProperties: false
      properties:
        strength: {type: number, minimum: 0, default: 1.0, description: "0 = identical to the base terrain"}
        height_map:
          type: object
          additionalProperties: false
          required: [heights, centerline]
          description: "with terrain.height_map: this deformed terrain's own height map and centerline (the other height_map keys are the base's unless given)"
          properties:
            heights: {type: string, minLength: 1}
            centerline: {type: string, minLength: 1}
            spacing: {type: number, exclusiveMinimum: 0}
            origin: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
            fill: {enum: [error, nearest]}
            scale: {type: number, exclusiveMinimum: 0}
            offset: {type: number}
            halfwidth: {type: number, exclusiveMinimum: 0}
            emitter_s: {type: number, minimum: 0}
        change:
          type: object
          default: {}
          additionalProperties: false
          description: "additive change of base terrain parameters at strength 1"
          properties:
            slope: {type: number}
            channel_width: {type: number}
            channel_depth: {type: number}
            width_change: {type: number}
            meander_amplitude: {type: number}
            meander_wavelength: {type: number}
            meander_phase: {type: number}
            offset: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
        add_bends:
          type: array
          default: []
          description: "bends added to the centerline, amplitudes scaled by strength"
          items:
            type: object
            additionalProperties: false
            required: [center, spread, amplitude]
            properties:
              center: {type: number}
              spread: {type: number, exclusiveMinimum: 0}
              amplitude: {type: number}

  simulation:
    type: object
    additionalProperties: false
    default: {}
    properties:
      resolutions:
        type: object
        additionalProperties: false
        default: {}
        description: "particle radius r per resolution; spacing 2r, support radius 4r"
        properties:
          low: {type: number, exclusiveMinimum: 0, default: 0.02}
          medium: {type: number, exclusiveMinimum: 0, default: 0.014}
          high: {type: number, exclusiveMinimum: 0, default: 0.01}
      frames: {type: integer, minimum: 1, maximum: 100000, default: 63, description: "frames stored (the paper stores 63)"}
      frame_rate: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 30.0}
      spinup: {type: number, minimum: 0, default: 1.0, description: "simulated time before the first stored frame"}
      rest_density: {type: number, exclusiveMinimum: 0, default: 1000.0}
      gravity: {type: number, minimum: 0, default: 9.81}
      density_tolerance: {type: number, exclusiveMinimum: 0, maximum: 0.1, default: 0.0005, description: "average density error target of the constant-density solve"}
      divergence_tolerance: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.001, description: "average divergence error (per step, relative) of the divergence-free solve"}
      min_iterations: {type: integer, minimum: 0, maximum: 100000, default: 2}
      max_iterations: {type: integer, minimum: 1, maximum: 100000, default: 100}
      divergence_solve: {type: boolean, default: true}
      cfl: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.4, description: "dt = cfl * 2r / max speed, clipped to [dt_min, dt_max] (SPlisHSPlasH cflMethod 1: cfl = 0.4 * cflFactor)"}
      dt_min: {type: number, exclusiveMinimum: 0, default: 0.00001}
      dt_max: {type: number, exclusiveMinimum: 0, default: 0.005}
      viscosity: {type: number, minimum: 0, default: 0.01, description: "XSPH velocity smoothing coefficient"}
      max_speed: {type: number, exclusiveMinimum: 0, default: 20.0, description: "a particle faster than this stops the run as unstable"}
      reorder_every: {type: integer, minimum: 1, maximum: 1000000, default: 1, description: "steps between spatial re-sorts of the particles (1: every step, then the neighbour scan reads the particles in cell order directly)"}
      min_particles_per_thread: {type: integer, minimum: 1, maximum: 100000000, default: 5000, description: "a step uses only as many threads as give each at least this many fluid particles (at least one): on a shared machine a short parallel loop waits longer for a descheduled thread than it saves"}
      boundary_margin: {type: number, minimum: 0, default: 0.1, description: "terrain sampled as boundary only within the channel band plus this margin"}
      emitter_speed: {type: number, exclusiveMinimum: 0, default: 1.0, description: "inflow speed along the channel tangent"}
      emitter_jitter: {type: number, minimum: 0, maximum: 0.5, default: 0.05, description: "random offset of emitted particles, in particle spacings"}
      divergence_min_iterations: {type: integer, minimum: 0, maximum: 100000, default: 1, description: "minimum Jacobi iterations of the divergence-free solve"}
      divergence_max_iterations: {type: integer, minimum: 1, maximum: 100000, default: 100}
      divergence_min_neighbours: {type: integer, minimum: 0, maximum: 100000, default: 20, description: "particles with fewer fluid+boundary neighbours are left out of the divergence solve (free surface)"}
      warm_start: {type: number, minimum: 0, maximum: 1, default: 0.5, description: "fraction of the previous step's stiffness used as the first Jacobi iterate (0 = cold start)"}
      warm_start_compressed_only: {type: boolean, default: true, description: "the warm start only where a particle is compressed at the start of the solve, as SPlisHSPlasH does; false: everywhere (benchmarks/tank_noise.py: lowers the resting tank's noise, costs pressure iterations, and the solve stops converging at density_tolerance 1e-4)"}
      max_step_displacement: {type: number, exclusiveMinimum: 0, default: 1.0, description: "a particle moving farther than this many particle spacings in one step stops the run as unstable (time step far too large)"}
      max_escape_fraction: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.02, description: "more than this fraction of the particles leaving the domain in one step stops the run as unstable (water tunnelling through walls)"}
      max_unconverged_steps: {type: integer, minimum: 1, maximum: 1000000, default: 20, description: "a pressure solve missing its tolerance this many steps in a row stops the run as unstable"}
      boundary_spacing: {type: number, exclusiveMinimum: 0, maximum: 2, default: 1.5, description: "boundary sample spacing in particle radii (one layer, Akinci volumes)"}
      wall_height: {type: number, exclusiveMinimum: 0, default: 0.2, description: "river walls (inlet plate, domain edges in the band) reach this far above the highest terrain in the band"}
      scenes:
        type: object
        additionalProperties: false
        default: {}
        description: "validation scenes (riverstudy scene): lengths in metres, boxes as [x, y, z] with z up"
        properties:
          tank:
            type: object
            additionalProperties: false
            default: {}
            description: "hydrostatic tank: water at rest in a closed-bottom box"
            properties:
              box: {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 3, maxItems: 3, default: [0.2, 0.2, 0.3]}
              water_depth: {type: number, exclusiveMinimum: 0, default: 0.2}
              particle_radius: {type: number, exclusiveMinimum: 0, default: 0.005}
              frames: {type: integer, minimum: 1, maximum: 100000, default: 11}
              frame_rate: {type: number, exclusiveMinimum: 0, default: 10.0}
              settle_time: {type: number, minimum: 0, default: 1.0, description: "seconds the placed water is simulated before t = 0 with its velocities damped (settle_damping_time), then put to rest; nothing of it is stored. Switched on at rest density, gravity makes the column fall and slosh while its pressure builds up; 0 = start from the placed lattice"}
              settle_damping_time: {type: number, exclusiveMinimum: 0, default: 0.1, description: "e-folding time [s] of the velocity damping while the tank settles"}
          dambreak:
            type: object
            additionalProperties: false
            default: {}
            description: "dam break: a water column of width a, height 2 a against the x = 0 wall, released at t = 0"
            properties:
              box: {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 3, maxItems: 3, default: [1.0, 0.1, 0.6]}
              column_width: {type: number, exclusiveMinimum: 0, default: 0.25, description: "a, along x"}
              column_height: {type: ["number", "null"], default: null, description: "null = 2 a"}
              column_depth: {type: ["number", "null"], default: null, description: "extent along y from the y = 0 wall; null = the box width"}
              particle_radius: {type: number, exclusiveMinimum: 0, default: 0.01}
              frames: {type: integer, minimum: 1, maximum: 100000, default: 51}
              frame_rate: {type: number, exclusiveMinimum: 0, default: 50.0}
              front_height: {type: number, exclusiveMinimum: 0, default: 1.5, description: "water within this many particle spacings of the floor counts as touching it (surge front)"}
      seeds:
        type: object
        additionalProperties: false
        default: {}
        properties:
          reference: {type: integer, minimum: 0, maximum: 4294967295, default: 1}
          ground_truth: {type: array, items: {type: integer, minimum: 0, maximum: 4294967295}, minItems: 2, maxItems: 16, uniqueItems: true, default: [1, 2], description: "ground-truth emitter seeds: the first is the ground truth every label is compared with; every pair of them is a noise-floor comparison (the summary's floor is their median, its interval their spread, metrics.interval_percentiles); each seed costs one high-res run per terrain, also at every sweep point"}
          target: {type: integer, minimum: 0, maximum: 4294967295, default: 1}
          replicates: {type: array, items: {type: integer, minimum: 0, maximum: 4294967295}, maxItems: 16, uniqueItems: true, default: [], description: "further seeds of every label's own random inputs, other than reference and target: per seed k each method runs again from the reference run and the target run of emitter seed k, and the low- and medium-res baselines are re-simulated with seed k; the summary gives each label's median over all its seeds and widens its intervals by their spread (each seed costs one high-res run on the base terrain and a low- and a medium-res run per deformed terrain; sweep points have none)"}

  method_a:
    type: object
    additionalProperties: false
    default: {}
    description: "method A (paper section 3): particles moved by a Laplace-smoothed field of terrain correspondences"
    properties:
      lattice_spacing: {type: number, exclusiveMinimum: 0, default: 0.04, description: "node spacing of the field lattice; must be below the channel width"}
      lattice_padding: {type: number, minimum: 0, default: 0.1, description: "lattice extends this far beyond terrains and particles"}
      max_lattice_nodes: {type: integer, minimum: 8, maximum: 1000000000, default: 4000000, description: "refuse lattices with more nodes than this (memory guard; raise lattice_spacing instead)"}
      correspondences: {type: integer, minimum: 1, maximum: 10000000, default: 3000, description: "corresponding point pairs sampled on the two terrain surfaces"}
      correspondence_band: {type: number, minimum: 0, default: 0.2, description: "sampled pairs cover the channel plus this band on each side"}
      correspondence_file: {type: ["string", "null"], default: null, description: "CSV with columns x0,y0,z0,x1,y1,z1 instead of sampled pairs (bring your own terrains)"}
      splat: {enum: ["nearest", "trilinear"], default: "nearest", description: "pair -> lattice: fix the nearest node, or the cell's 8 corners with trilinear weights; pairs sharing a node are (weight-)averaged"}
      solver: {enum: ["direct", "cg"], default: "cg", description: "Laplace solve: cg (conjugate gradients, fast on large lattices) or direct (sparse LU, small lattices and reference)"}
      cg_preconditioner: {enum: ["multigrid", "jacobi"], default: "multigrid", description: "cg only: geometric multigrid V-cycle (size-independent iteration count) or Jacobi (for comparison)"}
      cg_tolerance: {type: number, exclusiveMinimum: 0, default: 1.0e-10, description: "cg only: stop at this residual relative to the right-hand side, per component"}
      cg_max_iterations: {type: integer, minimum: 1, maximum: 1000000, default: 500, description: "cg only: fail (clear error) beyond this many iterations"}
      direct_max_unknowns: {type: integer, minimum: 1, maximum: 100000000, default: 100000, description: "direct only: refuse larger systems (sparse LU fill-in would exhaust memory); use cg"}

  method_b:
    type: object
    additionalProperties: false
    default: {}
    properties:
      groups: {type: integer, minimum: 1, maximum: 100000, default: 16, description: "number G of groups along the flow, the same for reference and target"}
      binning: {enum: ["equal_width", "equal_count"], default: "equal_width", description: "group borders equally spaced in the grouping coordinate, or holding equal particle counts"}
      grouping: {enum: ["all_frames", "per_frame"], default: "all_frames", description: "all_frames: all frames superimposed, one transform set (paper Fig. 3(b)); per_frame: transforms per frame"}
      smoothing_window: {type: integer, minimum: 1, maximum: 100000, default: 1, description: "per_frame only: group statistics pooled over this many frames (centred window) before fitting"}
      tangent_scale: {enum: ["unit", "spacing_ratio"], default: "unit", description: "scale along the flow tangent: 1, or target/reference ratio of group spacings"}
      min_group_particles: {type: integer, minimum: 3, maximum: 1000000000, default: 10, description: "a group with fewer particles in either set is not fitted; its transform is interpolated from its neighbours"}
      bin_quantum: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.125, description: "fine-bin width of the streamed grouping, in particle radii of the set; group borders are exact to this"}
      min_std_dev: {type: number, minimum: 0, default: 0.01, description: "a principal std dev at or below this (in reference particle radii) counts as zero variance: scale 1 along that axis"}
      scale_limit: {type: number, minimum: 1, default: 10.0, description: "per-axis scales are clamped to [1/scale_limit, scale_limit] (reported)"}
      isotropy_tolerance: {type: number, minimum: 0, maximum: 1, default: 0.05, description: "cross-sections whose two principal std devs differ by less than this fraction use the plane frame (lateral, up) as axes"}
      range_tolerance: {type: number, minimum: 0, default: 0.1, description: "reference and target grouping ranges differing by more than this fraction of the reference range are reported as a mismatch"}
      range_trim: {type: number, minimum: 0, exclusiveMaximum: 0.5, default: 0.001, description: "fraction of each set's particles left out at each end of its grouping-coordinate range when placing the group borders (they join the end groups), so a few stray particles do not move every equal-width border; 0 = borders over the full min..max range"}

  method_c:
    type: object
    additionalProperties: false
    default: {}
    description: "method C (beyond the paper): the stored high-res water carried onto the low-res target mass for mass (optimal transport between binned volumes), smoothed by method A's Laplace lattice (its solver keys method_a.solver and cg_*), velocities = the target's large scales + the reference's small scales"
    properties:
      cell: {type: number, exclusiveMinimum: 0, maximum: 1000, default: 1.0, description: "node spacing of the transport's bins (each particle's volume splatted trilinearly onto the nodes), in target (low-res) particle spacings"}
      map_cells: {type: integer, minimum: 1, maximum: 100, default: 2, description: "node spacing of the map's Laplace lattice, in cells: the bin displacements are averaged onto its nodes, so the map is smooth at this scale and keeps the reference's own detail below it"}
      lattice_padding: {type: number, minimum: 0, maximum: 1000, default: 2.0, description: "the lattice extends this far beyond the particles of both sets, in cells"}
      solver: {enum: ["exact", "entropic"], default: "exact", description: "transport plan: exact (network simplex, no blur) or entropic (semi-relaxed Sinkhorn, debiased; see benchmarks/transfer_solvers.py)"}
      blur: {type: number, exclusiveMinimum: 0, maximum: 100, default: 0.5, description: "entropic only: regularisation length in cells (the Sinkhorn epsilon is its square)"}
      mass_relaxation: {type: ["number", "null"], exclusiveMinimum: 0, maximum: 1000000, default: 3.0, description: "entropic only: the target's marginal is penalised by KL with weight (this length in cells)^2, so water far from where the target has room stays near its own place; null = balanced"}
      max_iterations: {type: integer, minimum: 1, maximum: 1000000, default: 3000, description: "entropic only: Sinkhorn iterations at most per plan"}
      tolerance: {type: number, exclusiveMinimum: 0, maximum: 1, default: 1.0e-7, description: "entropic only: Sinkhorn stops once the change of its scaling vectors is below this"}
      plan_stride: {type: integer, minimum: 1, maximum: 100000, default: 3, description: "a transport plan every this many frames (and the last); every frame's map is fitted in time to the plans' maps (time_sigma): the plan is most of method C's cost (measured in benchmarks/README.md)"}
      passes: {type: integer, minimum: 1, maximum: 16, default: 1, description: "transports per plan frame: 1 = the plan's barycentric map; k > 1 carries the carried water onto the target again k - 1 times (a new plan and map each) and fits one map to the composed displacements, which takes back part of the narrowing a barycentric map gives at the water's shallow edges, for about one more plan's cost per pass (benchmarks/README.md, \"Why method C's water is narrower\")"}
      time_sigma: {type: number, minimum: 0, maximum: 100000, default: 3.0, description: "coherence in time: each frame's map is the local-linear fit, with Gaussian weights of this many frames, to the maps of the plans within 3 time_sigma of it (and the two around the frame): a map moving linearly in time is kept exactly, the plans' noise averaged, no kink at the plan frames; 0 = linear interpolation between plans"}
      space_sigma: {type: number, minimum: 0, maximum: 100, default: 0.0, description: "coherence along the particles' paths: each plan's map is smoothed by a Gaussian of this many map-lattice nodes (odd reflection at the lattice's faces, so rigid and uniform maps are kept); without it the plan's node-to-node dithering makes the carried water jitter as it flows through the map (measured in benchmarks/README.md); 0 = none"}
      path_sigma: {type: number, minimum: 0, maximum: 100000, default: 1.0, description: "coherence along the particles' paths: each carried particle's displacement is the local-linear fit, with Gaussian weights of this many frames, to its own displacements in the frames within 3 path_sigma that hold it (paired by id): removes the jitter a particle picks up flowing through the map's node-scale roughness, keeps a displacement changing linearly in time; 0 = none"}
      velocity_split: {type: number, exclusiveMinimum: 0, maximum: 1000, default: 2.0, description: "scale separating the target's large-scale velocity from the reference's small-scale part, in target particle spacings"}
      map_tolerance: {type: ["number", "null"], exclusiveMinimum: 0, maximum: 1, default: null, description: "cg only: the map's Laplace solve stops at this residual relative to the right-hand side, per component; the plan's own dither is about 0.4 cells, so a map solved far below that changes nothing measurable (benchmarks/README.md); null = method_a.cg_tolerance"}

  correction:
    type: object
    additionalProperties: false
    default: {}
    properties:
      max_iterations: {type: integer, minimum: 0, maximum: 100000, default: 40, description: "Jacobi iterations of the unilateral density projection per frame at most (0 = only the terrain constraint)"}
      tolerance: {type: ["number", "null"], exclusiveMinimum: 0, default: null, description: "stop once the mean compression max(rho/rho0 - 1, 0) of the interior particles (metrics.interior_min_neighbours) is at most this; null = simulation.density_tolerance, the average density error the simulations themselves reach"}
      max_compression: {type: number, exclusiveMinimum: 0, default: 0.02, description: "and go on until no interior particle is compressed by more than this (the simulations stay below about 0.025)"}
      max_step: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.35, description: "largest move of a particle per iteration, in particle spacings (larger steps need fewer iterations but undo a squeeze less faithfully: 0.2 / 0.35 / 0.5 took 5.5 / 4.4 / 3.7 iterations per frame on the quick study's method B and left a squeezed test block at 0.79 / 0.82 / 0.86 of its Chamfer distance to the unsqueezed water)"}
      dead_band: {type: ["number", "null"], minimum: 0, default: null, description: "compression max(rho/rho0 - 1, 0) up to which a particle does not act, so the last iterations touch only the water still compressed; at most the tolerance (then the mean criterion still holds once every particle is inside the band); null = the tolerance"}
      late_band: {type: number, minimum: 0, maximum: 1, default: 0.5, description: "once the mean compression meets the tolerance and only the largest does not, only particles compressed by more than this fraction of max_compression act (0: the dead band stays; moving everyone above the dead band cost 3-10 % more evaluations on the quick study for no gain in the criteria)"}
      relaxation: {type: number, exclusiveMinimum: 0, maximum: 2, default: 1.0, description: "Jacobi factor on each position update; above 1 over-expands (measured), below 1 needs more iterations"}
      softness: {type: number, minimum: 0, default: 0.0, description: "constraint softness epsilon added to the denominator of each multiplier, in 1/spacing^2; 0 = hard constraint"}
      terrain_clearance: {type: number, minimum: 0, default: 1.0, description: "hard terrain constraint z >= H(x, y) + clearance, in particle radii"}
      grid_cell: {type: number, minimum: 0, default: 0.0, description: "optional global first stage: cell of the pressure-Poisson grid projection, in particle spacings (2 recommended); 0 = particle iteration only"}
      grid_scale: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.7, description: "fraction of the grid stage's displacement applied before the particle iteration (1 over-expands, measured)"}

  metrics:
    type: object
    additionalProperties: false
    default: {}
    properties:
      voxel_size: {type: number, exclusiveMinimum: 0, default: 0.02}
      occupancy_threshold: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.5}
      s_bins: {type: integer, minimum: 1, maximum: 100000, default: 24}
      width_percentiles:
        type: array
        items: {type: number, minimum: 0, maximum: 100}
        minItems: 2
        maxItems: 2
        default: [5, 95]
      hausdorff_percentile: {type: number, minimum: 50, maximum: 100, default: 95}
      interior_min_neighbours: {type: integer, minimum: 1, maximum: 100000, default: 25, description: "particles with fewer fluid+boundary neighbours count as free surface"}
      breakdown_multiple: {type: number, exclusiveMinimum: 1, default: 4.0, description: "a method breaks down where its error exceeds this multiple of the noise floor"}
      interval_percentiles:
        type: array
        items: {type: number, minimum: 0, maximum: 100}
        minItems: 2
        maxItems: 2
        default: [0, 100]
        description: "the spread of the noise floor over its seed pairs reported as the summary's interval (columns *_lo, *_hi): these percentiles of the pairs' values ([0, 100]: smallest to largest); a breakdown is called only when the lower end of the worst multiple's interval exceeds breakdown_multiple"
      breakdown_errors:
        type: array
        items: {enum: ["chamfer_x_floor", "hausdorff_x_floor", "iou_error_x_floor", "iou_time_averaged_error_x_floor", "width_ratio_mad_x_floor", "depth_ratio_mad_x_floor", "velocity_error_x_floor", "kinetic_energy_error_x_floor", "flow_velocity_ratio_mad_x_floor", "volume_profile_error_x_floor", "volume_deficit_max_x_floor", "sliced_wasserstein_x_floor", "sliced_wasserstein_phase_x_floor", "flicker_occupancy_error_x_floor", "flicker_acceleration_error_x_floor"]}
        minItems: 1
        uniqueItems: true
        default: ["chamfer_x_floor", "hausdorff_x_floor", "iou_error_x_floor", "iou_time_averaged_error_x_floor", "width_ratio_mad_x_floor", "depth_ratio_mad_x_floor"]
        description: "the breakdown criterion: a label breaks down (summary breaks_down, sweep reason) where the largest of these noise-floor multiples (summary worst_x_floor) exceeds breakdown_multiple"
      occupancy_support_voxels: {type: number, minimum: 1, default: 2.0, description: "support radius of the kernel that deposits particle volume onto the voxel grid, in voxels; the particles' own support radius 4r is used where larger"}
      width_min_particles: {type: integer, minimum: 1, maximum: 1000000000, default: 20, description: "an s-bin with fewer particles of either set has no width/depth (NaN)"}
      density_excess: {type: number, exclusiveMinimum: 0, default: 0.01, description: "relative density error above which an interior particle counts as compressed (or expanded) in the fraction statistics"}
      wasserstein_projections: {type: integer, minimum: 1, maximum: 100000, default: 32, description: "random unit directions of the sliced Wasserstein distance (drawn once from study.seed, the same for every frame and label); the estimate's relative spread over direction sets is about 0.45 / sqrt(projections)"}
      wasserstein_max_particles: {type: integer, minimum: 100, maximum: 1000000000, default: 100000, description: "each set is subsampled (fixed seed, study.seed) to at most this many particles before the sliced Wasserstein distance (cost ~ projections x particles x log particles, 0.2 s for 2 x 20 000 particles and 32 directions); below the set's size the subsample adds sampling noise of order extent / sqrt(m) that dominates small distances such as the noise floor's (4-20x at 4 000-20 000 of 32 000 particles, benchmarks/sliced_wasserstein.py), so keep it above the sets' sizes and bound the cost with wasserstein_frame_stride"}
      wasserstein_velocity_time: {type: number, exclusiveMinimum: 0, default: 0.05, description: "seconds: velocities enter the phase-space Wasserstein distance times this (a velocity error of 1 m/s weighs like a position error of this many metres)"}
      wasserstein_frame_stride: {type: integer, minimum: 1, maximum: 100000, default: 10, description: "the sliced Wasserstein distances are computed on every this-many-th frame (frames 0, k, 2k, ...) to bound the metrics' cost"}

  render:
    type: object
    additionalProperties: false
    default: {}
    properties:
      window_size: {type: array, items: {type: integer, minimum: 64, maximum: 16384}, minItems: 2, maxItems: 2, default: [1200, 800]}
      frame: {type: integer, minimum: -100000, maximum: 100000, default: -1, description: "frame shown in figures; -1 = last"}
      surface_resolution: {type: number, exclusiveMinimum: 0, default: 0.5, description: "surface grid cell in particle radii"}
      surface_level: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.5, description: "water surface = this iso-level of the volume-fraction field (0.5: the surface of the particle cells)"}
      surface_smoothing: {type: integer, minimum: 0, maximum: 100000, default: 20, description: "Taubin smoothing iterations of the water surface (0 = the raw flying-edges surface)"}
      surface_support_voxels: {type: number, minimum: 1, default: 2.0, description: "least reach of the volume-deposit kernel in surface cells (the SPH support 4r is used where larger)"}
      surface_max_voxels: {type: integer, minimum: 1000, maximum: 10000000000, default: 40000000, description: "surface grids larger than this are coarsened (logged) to bound memory (8 bytes a voxel)"}
      view_margin: {type: number, minimum: 0, default: 1.0, description: "scene figures frame the channel plus this many channel half-widths on each side"}
      accuracy_errors:
        type: array
        items: {enum: ["chamfer_x_floor", "hausdorff_x_floor", "iou_error_x_floor", "iou_time_averaged_error_x_floor", "width_ratio_mad_x_floor", "depth_ratio_mad_x_floor", "velocity_error_x_floor", "kinetic_energy_error_x_floor", "flow_velocity_ratio_mad_x_floor", "volume_profile_error_x_floor", "volume_deficit_max_x_floor", "sliced_wasserstein_x_floor", "sliced_wasserstein_phase_x_floor", "flicker_occupancy_error_x_floor", "flicker_acceleration_error_x_floor", "worst_x_floor"]}
        minItems: 1
        default: ["chamfer_x_floor", "width_ratio_mad_x_floor", "iou_time_averaged_error_x_floor"]
        description: "summary columns (noise-floor multiples) plotted against wall time, one panel each, and against the sweep parameters"
      stability_errors:
        type: array
        items: {enum: ["chamfer_x_floor", "hausdorff_x_floor", "iou_error_x_floor", "iou_time_averaged_error_x_floor", "width_ratio_mad_x_floor", "depth_ratio_mad_x_floor", "velocity_error_x_floor", "kinetic_energy_error_x_floor", "flow_velocity_ratio_mad_x_floor", "volume_profile_error_x_floor", "volume_deficit_max_x_floor", "sliced_wasserstein_x_floor", "sliced_wasserstein_phase_x_floor", "flicker_occupancy_error_x_floor", "flicker_acceleration_error_x_floor", "worst_x_floor"]}
        minItems: 1
        uniqueItems: true
        default: ["chamfer_x_floor", "width_ratio_mad_x_floor", "iou_time_averaged_error_x_floor", "worst_x_floor"]
        description: "stability map panels: each error against deformation strength; a method breaks down in a panel where that error is above metrics.breakdown_multiple noise floors (or has no result)"
      target_style: {enum: ["particles", "surface"], default: "particles", description: "Figure 6(d): the low-res target drawn as its particles (at their radius) or as its reconstructed surface"}
      report_pdf: {enum: ["auto", "always", "never"], default: "auto", description: "also print the report to PDF (WeasyPrint, extra 'pdf'): auto = where the toolchain is installed, always = fail up front where it is not"}

  sweeps:
    type: object
    additionalProperties: false
    default: {}
    properties:
      table: {type: ["string", "null"], default: null, description: "TSV of sweep points, columns strength, target_radius, groups, lattice_spacing, correspondences (any subset) and optionally deformation (the terrain family a row varies, default sweeps.deformation); the strength rows are the stability map, one curve per family; null = no sweep"}
      deformation: {type: ["string", "null"], default: null, description: "the deformation the sweep rows vary unless they name one (null = the first by name)"}
      methods:
        type: array
        items: {enum: ["A", "B", "A+", "B+", "B-flow", "C", "C+"]}
        uniqueItems: true
        default: ["A", "B", "B-flow", "A+", "B+", "C", "C+"]
        description: "methods evaluated at every sweep point (the low-res baseline always is)"
      stability_baseline: {enum: ["floor", "unchanged"], default: "floor", description: "the stability map's breakdown criterion: 'floor' = an error breaks down where its noise-floor multiple exceeds metrics.breakdown_multiple; 'unchanged' = where it exceeds that multiple of the larger of the floor and the method's own error on the unchanged terrain (strength 0, which the sweep must then hold for every family): how far a terrain may be deformed before the method gets that much worse than it already is without any deformation"}
      stability_floor: {enum: ["point", "family"], default: "point", description: "the noise floor the stability map's multiples are taken against: 'point' = each sweep point's own seed pair (the summary's multiples); 'family' = the pairs of every strength of the terrain family together (their median, and a breakdown called only above their whole spread, metrics.interval_percentiles): a point's single pair of a small error (a flicker ratio, a reach's deficit) moves by an order of magnitude from one strength to the next; pooling assumes that the truth's seed-to-seed noise does not depend on the deformation"}
      medium_reference: {type: boolean, default: false, description: "also re-simulate at medium resolution (simulation.resolutions.medium, seed simulation.seeds.target) at every sweep point: the medium-res re-simulation's error is the stability map's second reference line beside the seed floor, the honest cheap alternative (costs one medium-res run per swept terrain)"}

  docs:
    type: object
    additionalProperties: false
    default: {}
    description: "where `snakemake --cores all docs` writes the study's pages in the repository (tracked files outside results/): the default study owns docs/results.md and the README's results summary; another study (scaling) writes its own page and README block so that neither overwrites the other"
    properties:
      page: {type: string, minLength: 1, default: "docs/results.md", description: "the study write-up as Markdown (paper/study.md.j2)"}
      figures: {type: string, minLength: 1, default: "docs/figures", description: "folder the page's figures are copied to"}
      readme_block: {type: ["string", "null"], pattern: "^[a-z][a-z0-9-]*$", default: "results-summary", description: "name of the README block (between '<!-- NAME:start ... -->' and '<!-- NAME:end -->') the summary is written into; null = the README is left alone"}
      summary_template: {type: string, minLength: 1, default: "paper/summary.md.j2", description: "Jinja2 template of that README block, relative to the repository"}

  scaling:
    type: object
    additionalProperties: false
    default: {}
    description: "the scaling study: the whole comparison repeated with the high-resolution radius at several levels (variants '@high_radius=r' of the reference, the ground-truth seeds and every method; the low-res target of method B and both baselines keep their radii: they are the cheap alternatives whose cost does not grow with the stored resolution)"
    properties:
      levels:
        type: array
        items: {type: number, exclusiveMinimum: 0}
        uniqueItems: true
        default: []
        description: "high-resolution particle radii [m] run by `all`, at least two, one of them simulation.resolutions.high (the study's own level); [] = no scaling study"
      cluster_levels:
        type: array
        items: {type: number, exclusiveMinimum: 0}
        uniqueItems: true
        default: []
        description: "finer radii [m] listed for a cluster (the SLURM profile): run only when scaling.run_cluster_levels is true; the report projects their cost from the fit either way"
      run_cluster_levels: {type: boolean, default: false, description: "also run scaling.cluster_levels (the overlay workflows/config/scaling-cluster.yaml, with the SLURM profile)"}
      speedup_targets:
        type: object
        propertyNames: {enum: ["A", "B", "A+", "B+", "B-flow", "C", "C+", "low", "medium"]}
        additionalProperties: {type: number, exclusiveMinimum: 1, maximum: 1000000000}
        default: {A: 100, B: 10}
        description: "method or baseline -> a speed-up over the high-res re-simulation; the scaling tables give the particle count at which its fitted cost reaches it"
      projection_counts:
        type: array
        items: {type: number, minimum: 1, maximum: 1000000000000}
        minItems: 1
        default: [1000000, 10000000]
        description: "particle counts at which every stage's fitted cost is projected"
      converged_multiple: {type: number, minimum: 1, default: 2, description: "a level's ground truth counts as converged when it lies within this many times its own seed-to-seed floor of the finest level's truth on every error (Chamfer, 1 - IoU of the mean flow, width); the report names the coarsest such level and what its high-res run costs"}
      layer_column: {type: number, exclusiveMinimum: 0, default: 0.03, description: "plan-view column size [m] over which each level's stored water is measured in particle layers deep (the convergence table's layers_median and layers_p90)"}
      bootstrap_draws: {type: integer, minimum: 10, maximum: 1000000, default: 400, description: "parameter sets drawn from each fit's covariance for the ±1σ intervals of projections and crossovers"}
