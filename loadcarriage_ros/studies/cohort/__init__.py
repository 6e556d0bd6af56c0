"""Cohort studies: convert / validate / sweep / optimize over many trials and conditions, on Dask.

A **manifest** (YAML, paths relative to the manifest's folder) lists the trials and the
conditions::

    study: pack-cohort                 # name, written in every row
    tasks: [convert, validate, sweep, optimize]
    write_bags: true                   # convert also writes OUTPUT/bags/<id> (for `run --bag`)
    pipeline_config: ../config/pipeline.yaml       # optional (default config/pipeline.yaml)
    pack_config: ../config/pack.yaml               # optional base pack (geometry, K0, straps)
    conditions:
      pack_mass: [10, 20]                          # kg, the loads
      suspensions: [{k: 0.4, zeta: 0.3}, {k: 1.0, zeta: 0.3}]   # or grid: {k: [...], zeta: [...]}
    optimize: {objective: strap_peak, bounds: "k=0.2:1,zeta=0.15:0.6", max_travel: 0.05,
               no_tensile: true, fn_band: [0.5, 2.5], popsize: 8, maxiter: 20, seed: 0}
    trials:
      - id: gait2354                               # markers + marker map (+ static, grf, mass)
        markers: ../../shared/data/gait2354/subject01_walk1.trc
        static: ../../shared/data/gait2354/subject01_static.trc
        marker_map: ../config/markers_gait2354.yaml
        grf: ../../shared/data/gait2354/subject01_walk1_grf.mot
      - id: bundled                                # or a converted bag
        bag: ../bags/gait2354_walk1
      - id: gait2354_heavy                         # a synthetic variant of another trial
        variant_of: gait2354
        scale_mass: 1.25                           # body mass x 1.25
      - id: gait2354_120hz
        variant_of: gait2354
        resample_hz: 120                           # frames resampled (cubic spline) to 120 Hz

Tasks per trial (one Dask task per trial: the kinematics are prepared once and every condition
reuses them, as ``sweep`` does):

* ``convert``: markers -> sagittal segments (io/trial.load_trial), one row: frames, rate, body
  mass and where it came from; with ``write_bags`` also the segment bag ``OUTPUT/bags/<id>``
  (variant applied, provenance in its metadata: the ``bag`` column);
* ``validate``: the kinematics-only ground reactions against the trial's force plates
  (validation.validate_trial; a trial without plates gets a ``skipped`` row saying so);
* ``sweep``: one row per pack mass x suspension (and the unloaded reference): the sweep's tidy
  row (sweep.summary_row) plus the optimiser's metrics (optimize.trial_metrics);
* ``optimize``: one row per pack mass: the optimum (optimize.optimize_design) and the best
  paper-grid point under the same objective and constraints.

**The table** (``study.parquet`` and ``study.csv``): one row per (trial, task, condition), rows in
manifest order, every row with its provenance: ``sources`` (each source file's name and
sha256), ``params`` (the row's parameters as JSON), ``input_hash`` (the trial task's content
hash), ``code_version`` and ``git_commit``. A failing trial is a row with ``status = failed``
and the ``error`` (also in ``study.log``), never the end of the study.

**Re-runs**: the content hash covers the sources' bytes, the trial's spec, the conditions, the
tasks and their parameters, the config files' bytes and the code version; a trial whose hash has
a cached result under ``OUTPUT/cache/`` is not recomputed. Failed trials are not cached.

**Dask** (distributed): a local cluster by default (``workers`` processes, one thread each,
started and closed by the study), or an existing scheduler (``scheduler="tcp://HOST:8786"``;
its workers must import this package and see the manifest's files at the same paths). A task
whose worker dies is rescheduled by the scheduler (``distributed.scheduler.allowed-failures``);
one that kills workers too often comes back as a failed row. ``workers=0`` runs serially in this
process without Dask: same rows, same numbers.
"""

from .manifest import TASKS, Manifest, TrialSpec, load_manifest
from .provenance import code_version, input_hash, path_sha256
from .run import (BASE_COLUMNS, StudyResult, TrialJob, resample_frames, run_study, run_trial,
                  table_columns)
