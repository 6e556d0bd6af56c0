"""The paper's suspension study (Ren, Jones & Howard 2005, Figs 5-11): a grid of pack
suspensions on one trial, the same kinematics for every set (no rclpy).

``engine``      sets, the prepared trial, one evaluation per set, the tidy row, the parallel map
``findings``    the study's findings as functions of the rows (what report.md states)
``mee_plates``  MEE kinematics-only against plate-driven on the same kinematics
``inputs``      a bag + configuration -> the sweep's inputs
``files``       sweep.csv / history_<label>.csv / sweep.json (the CSV format: io/tables.py)
``figures``     the paper's figures from a written sweep folder (matplotlib)

Commands: ``loadcarriage sweep``, ``figures``, ``report`` (commands/). The names below are the
public ones of those modules, importable from the package.
"""

from .engine import (AUTO_SERIAL_BELOW_S, JOINT_NAMES, LEG_JOINTS, NONLINEAR_KEYS, PAPER_HISTORY,
                     PAPER_K, PAPER_ZETA, ROW_COLUMNS, PreparedTrial, SuspensionSet, SweepResult,
                     available_cores, check_nonlinear, check_set_values, evaluate, history_columns,
                     history_table, parameter_grid, prepare_trial, run_sweep, summary_row,
                     sweep_trial)
from .files import PLATE_MEE_COLUMNS, history_filename, write_plate_comparison, write_sweep
from .findings import (PEAK_COLUMNS, better_rule, flagged_sets, foot_fit, grid_rows,
                       grid_summary, joint_ranges, k0_findings, largest_differences, loaded_row,
                       mean_load_increase, mean_position, narrowest_window, near_resonance,
                       neighbour_pairs, one_percent_holds, pack_force_at_ground_peak,
                       pack_peak_steps, peak_changes, scan_extremes, spread, step_frequency,
                       trend_lines, varying_joints, weight_deviation)
from .inputs import load_inputs
from .mee_plates import MeeComparison, compare_mee, mee_vs_plates, plate_comparison
