"""Kinematics-only predictions against measurements: ground reactions per foot against force
plates, joint moments against OpenSim's inverse dynamics, gait events against the plates'
(no rclpy; docs/validation.md).

``analysis``  resampling and low-pass of the plates, comparison masks, metrics, the transfer fit
``plots``     the figures (matplotlib)
``loo``       the defaults chosen by leave-one-trial-out over the shared trials
              (``python -m loadcarriage_ros.studies.validation.loo``)
``estimator_loo`` the default streaming estimator chosen the same way, and its robustness
              (``python -m loadcarriage_ros.studies.validation.loo --estimator``)

The plates themselves are read in io/ (io/plates.py: one entry point over the plate formats).
"""

from .analysis import (MOMENT_SIGNS, Masks, MeasuredGRF, Validation, compare_grf,
                       compare_moments, comparison_masks, cop_off_foot_stances, event_errors,
                       fit_transfer, lowpass_plates, measured_double_supports, measured_ground_id,
                       moment_mapping, plate_driven_moments, plate_events, plates_to_frames,
                       shift_events, validate_trial, zero_phase_no_pack)
from .plots import plot_double_supports, plot_validation
