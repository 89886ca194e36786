$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  riverstudy study config. Every knob of the study lives here; code holds no study constants.
  Lengths in metres, times in seconds, SI units throughout; z is up, the river runs along +x.
type: object
additionalProperties: false
required: [study, terrain]
properties:

  study:
    type: object
    additionalProperties: false
    required: [name]
    properties:
      name: {type: string, minLength: 1, pattern: "^[A-Za-z0-9_.-]+$", description: "results land under results/<name>/"}
      seed: {type: integer, minimum: 0, default: 1, description: "base seed; every random choice derives from it"}
      threads: {type: integer, minimum: 1, default: 2, description: "Numba threads per job"}
      methods:
        type: array
        items: {enum: ["A", "B", "A+", "B+", "B-flow"]}
        uniqueItems: true
        default: ["A", "B", "A+", "B+", "B-flow"]
        description: "deformation methods and variants to run"
      baselines:
        type: array
        items: {enum: ["low", "medium"]}
        uniqueItems: true
        default: ["low", "medium"]
        description: "re-simulation baselines a user would pick instead of deforming"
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
          seed: {type: integer, minimum: 0, default: 0}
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
    propertyNames: {pattern: "^[A-Za-z0-9_-]+$"}
    additionalProperties:
      type: object
      additionalProperties: false
      properties:
        strength: {type: number, minimum: 0, default: 1.0, description: "0 = identical to the base terrain"}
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
      frames: {type: integer, minimum: 1, default: 63, description: "frames stored (the paper stores 63)"}
      frame_rate: {type: number, exclusiveMinimum: 0, default: 30.0}
      spinup: {type: number, minimum: 0, default: 1.0, description: "simulated time before the first stored frame"}
      rest_density: {type: number, exclusiveMinimum: 0, default: 1000.0}
      gravity: {type: number, minimum: 0, default: 9.81}
      density_tolerance: {type: number, exclusiveMinimum: 0, maximum: 0.1, default: 0.0005, description: "average density error target of the constant-density solve"}
      divergence_tolerance: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.001, description: "average divergence error (per step, relative) of the divergence-free solve"}
      min_iterations: {type: integer, minimum: 0, default: 2}
      max_iterations: {type: integer, minimum: 1, default: 100}
      divergence_solve: {type: boolean, default: true}
      cfl: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.4, description: "dt = cfl * 2r / max speed, clipped to [dt_min, dt_max] (SPlisHSPlasH cflMethod 1: cfl = 0.4 * cflFactor)"}
      dt_min: {type: number, exclusiveMinimum: 0, default: 0.00001}
      dt_max: {type: number, exclusiveMinimum: 0, default: 0.005}
      viscosity: {type: number, minimum: 0, default: 0.01, description: "XSPH velocity smoothing coefficient"}
      max_speed: {type: number, exclusiveMinimum: 0, default: 20.0, description: "a particle faster than this stops the run as unstable"}
      reorder_every: {type: integer, minimum: 1, default: 25, description: "steps between spatial re-sorts of the particles"}
      boundary_margin: {type: number, minimum: 0, default: 0.1, description: "terrain sampled as boundary only within the channel band plus this margin"}
      emitter_speed: {type: number, exclusiveMinimum: 0, default: 1.0, description: "inflow speed along the channel tangent"}
      emitter_jitter: {type: number, minimum: 0, maximum: 0.5, default: 0.05, description: "random offset of emitted particles, in particle spacings"}
      divergence_min_iterations: {type: integer, minimum: 0, default: 1, description: "minimum Jacobi iterations of the divergence-free solve"}
      divergence_max_iterations: {type: integer, minimum: 1, default: 100}
      divergence_min_neighbours: {type: integer, minimum: 0, default: 20, description: "particles with fewer fluid+boundary neighbours are left out of the divergence solve (free surface)"}
      warm_start: {type: number, minimum: 0, maximum: 1, default: 0.5, description: "fraction of the previous step's stiffness used as the first Jacobi iterate (0 = cold start)"}
      max_step_displacement: {type: number, exclusiveMinimum: 0, default: 1.0, description: "a particle moving farther than this many particle spacings in one step stops the run as unstable (time step far too large)"}
      max_escape_fraction: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.02, description: "more than this fraction of the particles leaving the domain in one step stops the run as unstable (water tunnelling through walls)"}
      max_unconverged_steps: {type: integer, minimum: 1, default: 20, description: "a pressure solve missing its tolerance this many steps in a row stops the run as unstable"}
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
              frames: {type: integer, minimum: 1, default: 11}
              frame_rate: {type: number, exclusiveMinimum: 0, default: 10.0}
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
              frames: {type: integer, minimum: 1, default: 51}
              frame_rate: {type: number, exclusiveMinimum: 0, default: 50.0}
              front_height: {type: number, exclusiveMinimum: 0, default: 1.5, description: "water within this many particle spacings of the floor counts as touching it (surge front)"}
      seeds:
        type: object
        additionalProperties: false
        default: {}
        properties:
          reference: {type: integer, minimum: 0, default: 1}
          ground_truth: {type: array, items: {type: integer, minimum: 0}, minItems: 2, maxItems: 2, uniqueItems: true, default: [1, 2], description: "two seeds: the second gives the noise floor"}
          target: {type: integer, minimum: 0, default: 1}

  method_a:
    type: object
    additionalProperties: false
    default: {}
    properties:
      lattice_spacing: {type: number, exclusiveMinimum: 0, default: 0.04}
      lattice_padding: {type: number, minimum: 0, default: 0.1, description: "lattice extends this far beyond terrains and particles"}
      correspondences: {type: integer, minimum: 1, default: 3000, description: "corresponding point pairs sampled on the two terrain surfaces"}
      correspondence_band: {type: number, minimum: 0, default: 0.2, description: "sampled pairs cover the channel plus this band on each side"}
      correspondence_file: {type: ["string", "null"], default: null, description: "CSV with columns x0,y0,z0,x1,y1,z1 instead of sampled pairs"}
      splat: {enum: ["nearest", "trilinear"], default: "nearest"}
      solver: {enum: ["direct", "cg"], default: "direct"}
      cg_tolerance: {type: number, exclusiveMinimum: 0, default: 1.0e-10}

  method_b:
    type: object
    additionalProperties: false
    default: {}
    properties:
      groups: {type: integer, minimum: 1, default: 16}
      binning: {enum: ["equal_width", "equal_count"], default: "equal_width"}
      grouping: {enum: ["all_frames", "per_frame"], default: "all_frames"}
      smoothing_window: {type: integer, minimum: 1, default: 1, description: "per_frame only: frames averaged when smoothing transforms"}
      tangent_scale: {enum: ["unit", "spacing_ratio"], default: "unit"}
      min_group_particles: {type: integer, minimum: 3, default: 10}

  correction:
    type: object
    additionalProperties: false
    default: {}
    properties:
      projection_iterations: {type: integer, minimum: 0, default: 30}
      shifting_iterations: {type: integer, minimum: 0, default: 5}
      tolerance: {type: number, exclusiveMinimum: 0, default: 0.002}
      max_step: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.2, description: "largest move per iteration, in particle spacings"}

  metrics:
    type: object
    additionalProperties: false
    default: {}
    properties:
      voxel_size: {type: number, exclusiveMinimum: 0, default: 0.02}
      occupancy_threshold: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.5}
      s_bins: {type: integer, minimum: 1, default: 24}
      width_percentiles:
        type: array
        items: {type: number, minimum: 0, maximum: 100}
        minItems: 2
        maxItems: 2
        default: [5, 95]
      hausdorff_percentile: {type: number, minimum: 50, maximum: 100, default: 95}
      interior_min_neighbours: {type: integer, minimum: 1, default: 25, description: "particles with fewer fluid+boundary neighbours count as free surface"}
      breakdown_multiple: {type: number, exclusiveMinimum: 1, default: 4.0, description: "a method breaks down where its error exceeds this multiple of the noise floor"}

  render:
    type: object
    additionalProperties: false
    default: {}
    properties:
      window_size: {type: array, items: {type: integer, minimum: 64}, minItems: 2, maxItems: 2, default: [1200, 800]}
      frame: {type: integer, default: -1, description: "frame shown in figures; -1 = last"}
      surface_resolution: {type: number, exclusiveMinimum: 0, default: 0.5, description: "surface grid cell in particle radii"}

  sweeps:
    type: object
    additionalProperties: false
    default: {}
    properties:
      table: {type: ["string", "null"], default: null, description: "TSV of sweep points (one column per swept key); null = no sweep"}
      stability_strengths:
        type: array
        items: {type: number, minimum: 0}
        default: []
        description: "deformation strengths for the stability maps (applied to the first deformation)"
