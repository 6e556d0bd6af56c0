"""Batch studies over the core (no rclpy): one package (or module) per study, its analysis
apart from its file I/O, plots and report text.

``sweep/``       the paper's suspension study on one trial (loadcarriage sweep / figures / report)
``validation/``  kinematics-only predictions against force plates and OpenSim's inverse dynamics,
                 and the leave-one-trial-out choice of the defaults (loadcarriage validate)
``identify/``    suspension identification from rig tests, and the rig simulator
                 (loadcarriage identify / rig-sim)
``optimize/``    a suspension design searched under constraints (loadcarriage optimize)
``cohort/``      every study over many trials and conditions, on Dask (loadcarriage study)

Studies import ``core`` and ``io`` (file formats and table readers), never ``ros`` or
``commands``; a command in ``commands/`` parses options and calls one study.
"""
