# Cohort study over the shared trials (../shared/data beside the repo) and synthetic variants:
#   loadcarriage study config/studies/shared_trials.yaml --output out/study
# Paths are relative to this file. Schema: loadcarriage_ros/studies/cohort/, docs/optimize.md.
study: shared-trials
tasks: [convert, validate, sweep, optimize]
conditions:
  pack_mass: [10, 20]
  suspensions:
    - {k: 0.4, zeta: 0.3}
    - {k: 1.0, zeta: 0.3}
optimize:
  objective: strap_peak
  bounds: "k=0.2:1,zeta=0.15:0.6"
  max_travel: 0.05
  no_tensile: true
  popsize: 6
  maxiter: 15
trials:
  - id: gait2354
    markers: ../../../shared/data/gait2354/subject01_walk1.trc
    static: ../../../shared/data/gait2354/subject01_static.trc
    marker_map: ../markers_gait2354.yaml
    grf: ../../../shared/data/gait2354/subject01_walk1_grf.mot
  - id: gait2354_mass1.25
    variant_of: gait2354
    scale_mass: 1.25
  - id: gait2354_120hz
    variant_of: gait2354
    resample_hz: 120
  - id: walking5
    markers: ../../../shared/data/c3d/walking5.c3d
    marker_map: ../markers_walking5.yaml
  - id: bundled_bag
    bag: ../../bags/gait2354_walk1
