$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Workflow config of the DEM-versus-continuum validation pipeline (a campaign). Structure and types
  only; each merged case (deep_merge(defaults, geometry_defaults[its geometry], case)) is then
  checked semantically, per geometry, by continuum.case.validate_case. Misspelt keys are errors
  (additionalProperties: false).
type: object
additionalProperties: false
required: [cases, coarse_graining, calibration, dem]

$defs:
  number: {type: number}
  positive: {type: number, exclusiveMinimum: 0}
  posint: {type: integer, minimum: 1}
  bc:
    oneOf:
      - {type: string, enum: [neumann, gloc, zero]}
      - type: object
        additionalProperties: false
        required: [value]
        properties:
          value: {type: number, minimum: 0}
  coarse_graining:
    type: object
    additionalProperties: false
    properties:
      kernel: {type: string, enum: [gaussian, lucy, heaviside]}
      width: {$ref: "#/$defs/positive", description: "kernel width in units of d"}
      bins: {$ref: "#/$defs/posint"}
      skip_strain:
        oneOf:
          - {type: number, minimum: 0}
          - {const: auto}
        description: >-
          strain discarded at the start of the measured phase (run.transient_strain wins), or
          'auto': the start of the steady window detected by the DEM stage (manifest steady_state)
      skip_time:
        type: number
        minimum: 0
        description: >-
          time discarded at the start of the measured phase, in the run's time unit (the
          gravity-driven chutes, which have no wall-driven strain); replaces skip_strain
  dem_settings:
    type: object
    additionalProperties: false
    properties:
      np: {$ref: "#/$defs/posint", description: "MPI ranks of one DEM run"}
  defaults_plane:
    allOf:
      - $ref: "#/$defs/case_fragment"
      - properties:
          geometry: {enum: [plane_shear, shear_gravity]}
          fluidity_bc: {propertyNames: {enum: [bottom, top]}}
  # One case mapping, or a fragment of one (the defaults or a per-case override).
  case_fragment:
    type: object
    additionalProperties: false
    properties:
      name: {type: string, pattern: "^[A-Za-z0-9_.-]+$"}
      description: {type: string}
      geometry:
        type: string
        enum: [plane_shear, annular_shear, shear_gravity, vertical_chute, inclined_chute]
      dimension: {type: integer, enum: [2, 3]}
      engine: {type: string, enum: [lammps, liggghts]}
      grains:
        type: object
        additionalProperties: false
        properties:
          polydispersity: {type: number, minimum: 0, exclusiveMaximum: 1}
          friction: {type: number, minimum: 0}
          restitution: {type: number, exclusiveMinimum: 0, maximum: 1}
          stiffness: {$ref: "#/$defs/positive"}
          tangential_stiffness_ratio: {$ref: "#/$defs/positive"}
          tangential_damping_ratio: {type: number, minimum: 0}
      domain:
        type: object
        additionalProperties: false
        properties:
          H: {$ref: "#/$defs/positive"}
          L: {$ref: "#/$defs/positive"}
          W: {$ref: "#/$defs/positive"}
          r_inner: {$ref: "#/$defs/positive"}
          r_outer: {$ref: "#/$defs/positive"}
          theta_deg: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 90}
      loading:
        type: object
        additionalProperties: false
        properties:
          pressure: {$ref: "#/$defs/positive"}
          wall_velocity: {$ref: "#/$defs/number"}
          wall_omega: {$ref: "#/$defs/number"}
          shear_stress: {$ref: "#/$defs/positive"}
          gravity: {$ref: "#/$defs/positive"}
      material:
        type: object
        additionalProperties: false
        properties:
          d: {$ref: "#/$defs/positive"}
          rho_s: {$ref: "#/$defs/positive"}
          mu_s: {$ref: "#/$defs/positive"}
          b: {$ref: "#/$defs/positive"}
          mu_2: {$ref: "#/$defs/positive"}
          I_0: {$ref: "#/$defs/positive"}
          A: {type: number, minimum: 0}
          phi: {type: number, exclusiveMinimum: 0, maximum: 1}
      fluidity_bc:
        type: object
        propertyNames:
          enum: [bottom, top, inner, outer, left, right, base, surface]
        additionalProperties: {$ref: "#/$defs/bc"}
      run:
        type: object
        additionalProperties: false
        properties:
          strain: {$ref: "#/$defs/positive"}
          time: {$ref: "#/$defs/positive"}
          dumps: {$ref: "#/$defs/posint"}
          seed: {$ref: "#/$defs/posint"}
          np: {$ref: "#/$defs/posint"}
          prepare_time: {$ref: "#/$defs/positive"}
          transient_strain: {type: number, minimum: 0}
          dump_format: {enum: [binary, text], description: "DEM frame files (docs/contracts.md)"}
      dem: {$ref: "#/$defs/dem_settings"}
      coarse_graining: {$ref: "#/$defs/coarse_graining"}

properties:
  results:
    type: string
    default: results
    description: "directory that receives every output, log and benchmark (relative to the workdir)"
  defaults:
    $ref: "#/$defs/case_fragment"
    description: "case mapping fragment shared by every case (keys every geometry has)"
  geometry_defaults:
    type: object
    additionalProperties: false
    description: >-
      per geometry: a case fragment merged over `defaults` for the cases of that geometry (its
      gap, drive, fluidity boundary names...); the fluidity boundaries are the geometry's own
    properties:
      plane_shear: {$ref: "#/$defs/defaults_plane"}
      shear_gravity: {$ref: "#/$defs/defaults_plane"}
      annular_shear:
        allOf:
          - $ref: "#/$defs/case_fragment"
          - properties:
              geometry: {const: annular_shear}
              fluidity_bc: {propertyNames: {enum: [inner, outer]}}
      vertical_chute:
        allOf:
          - $ref: "#/$defs/case_fragment"
          - properties:
              geometry: {const: vertical_chute}
              fluidity_bc: {propertyNames: {enum: [left, right]}}
      inclined_chute:
        allOf:
          - $ref: "#/$defs/case_fragment"
          - properties:
              geometry: {const: inclined_chute}
              fluidity_bc: {propertyNames: {enum: [base, surface]}}
  cases:
    type: array
    minItems: 1
    description: "case fragments, each merged over the defaults (deep_merge)"
    items:
      allOf:
        - $ref: "#/$defs/case_fragment"
        - required: [name]
  coarse_graining:
    allOf:
      - $ref: "#/$defs/coarse_graining"
      - required: [kernel, width, bins]
  calibration:
    type: object
    additionalProperties: false
    required: [law]
    properties:
      law:
        type: string
        enum: [linear, jop]
        description: "local law fitted: linear mu = mu_s + b I; jop mu = mu_s + (mu_2 - mu_s)/(1 + I_0/I)"
      wall_margin:
        type: number
        minimum: 0
        default: 5
        description: "bins within this distance (in d) of a wall are left out of the fit"
      geometries:
        type: array
        minItems: 1
        items:
          type: string
          enum: [plane_shear]
        default: [plane_shear]
        description: >
          cases of these geometries feed the local law (homogeneous flows: plane_shear only;
          every case of the campaign feeds A)
      cases:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: string}
        description: >-
          the plane-shear cases whose bulk feeds the local law (--local-cases; instead of every
          case of `geometries`): e.g. the 2D runs of a campaign that also has 3D or
          other-engine plane-shear cases
      nonlocal_cases:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: string}
        description: >-
          the cases whose fields feed A (--nonlocal-cases); default every case of the campaign
          (when one is not plane_shear)
      method:
        type: string
        enum: [direct, inverse, both]
        default: both
        description: >-
          how A is measured: direct xi extraction, inverse fit with the steady solver, or both
          (A from the inverse fit, the direct value beside it)
      inverse_free:
        type: array
        uniqueItems: true
        items: {enum: [mu_s, b, mu_2, I_0]}
        description: "law parameters also fitted by the inverse fit (--inverse-free)"
      fit_wall_fluidity:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: string}
        description: >-
          boundaries (e.g. bottom top, outer) whose wall fluidity g_w is fitted jointly with A
          in every nonlocal case that has them (--fit-wall-fluidity)
      xi_wall_margin:
        type: number
        minimum: 0
        default: 2
        description: "nonlocal: bins closer to a wall than this many kernel widths are masked"
      A_bounds:
        type: array
        minItems: 2
        maxItems: 2
        items: {$ref: "#/$defs/positive"}
        default: [0.02, 3.0]
        description: "inverse fit: search interval of A"
      rate_floor:
        $ref: "#/$defs/positive"
        default: 1.0
        description: "inverse fit: log-rate floor, in median shear-rate errors of a case"
      inverse_drive:
        type: string
        enum: [fitted, wall, stress, near_wall]
        default: fitted
        description: >-
          inverse fit: what drives each solved case (--inverse-drive): fitted (each
          wall-driven case's drive and its fixed wall's slip fitted with A, so that wall slip
          is not read as nonlocality), or as `continuum solve --drive`: the measured wall
          speed, the measured wall shear stress, the DEM's near-wall velocities
      xi_kernel_correction:
        type: boolean
        default: true
        description: >-
          direct extraction: correct A and nu for the kernel's bias, measured by the same
          extraction on the nonlocal model's own noise-free tables at each table's kernel
          width (false: --no-xi-kernel-correction)
      xi_noise_replicas:
        type: integer
        minimum: 0
        default: 32
        description: >-
          direct extraction: noisy copies of the model's tables (noise with each table's own
          covariance) on which the whole extraction is re-run: the noise's bias of A and nu
          and the extraction's spread (0: none; --xi-noise-replicas)
      kinematic_g:
        type: boolean
        default: true
        description: >-
          direct extraction: extend g by the kinematic fluidity F(phi) dv / d where the shear
          rate is not resolved (false: --no-kinematic-g)
      bootstrap:
        type: integer
        minimum: 0
        default: 0
        description: >-
          parametric bootstrap replicates of the tables (0: none; ~1-2 s each): the spread of
          mu_s, b, A, nu, g_w beside the reported errors (--bootstrap)
      fix:
        type: object
        additionalProperties: false
        description: >-
          parameters held fixed in the fit (passed as --fix KEY=VALUE); A fixed is not
          measured
        properties:
          mu_s: {$ref: "#/$defs/positive"}
          b: {$ref: "#/$defs/positive"}
          mu_2: {$ref: "#/$defs/positive"}
          I_0: {$ref: "#/$defs/positive"}
          A: {type: number, minimum: 0}
  dem: {$ref: "#/$defs/dem_settings"}
  comparison:
    type: object
    additionalProperties: false
    properties:
      drives:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [wall, stress, near_wall]}
        default: [wall, stress, near_wall]
        description: >-
          the profiles scored against each case's DEM fields (continuum solve --drive): the wall
          speed (wall), the measured wall shear stress (stress; wall-driven geometries only) and
          the near-wall DEM velocities (near_wall)
