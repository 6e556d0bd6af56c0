"""Identification of a pack's suspension (eq. 7) from load-carriage rig tests, and the rig
simulator that makes such tests from a pack model (no rclpy; docs/identify.md).

``fit``      harmonic analysis of each test, the least-squares fit, hold-out checks, the PackModel
``report``   the identified pack's YAML and the report text
``rig_sim``  the rig (ram, mannequin, pack) simulated with core.pack.simulate_pack

The rig CSV format (reader and writer) is io/rig_csv.py.
"""

from .fit import (COND_MAX, TERM_SETS, TERMS, FitRefused, HarmonicTest, Identification,
                  NotSineTest, RigValidation, TestQuality, analyse_test, build_pack, check_design,
                  identify, parse_terms, predict_force, validate_on)
from .report import identified_pack_yaml, report_text
