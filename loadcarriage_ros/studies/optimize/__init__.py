"""A suspension design searched under constraints on one trial (no rclpy; docs/optimize.md).

``search``   the design space, metrics, objective and constraints, the search (differential
             evolution + polish), sensitivity, the Pareto front, the paper-grid comparison
``files``    the optimum's pack YAML, optimize.json / optimize.md / the figures, pareto.csv
``report``   the text of optimize.md
``figures``  the objective map, convergence and Pareto figures (matplotlib)

Every candidate is evaluated by the sweep's own kernel (studies.sweep.evaluate on the trial
prepared once). Command: ``loadcarriage optimize``; the cohort study runs it over many trials.
"""

from .files import pack_yaml_mismatch, pack_yaml_text, write_design
from .report import report_markdown
from .search import (METRICS, OBJECTIVES, PARAMETERS, Constraints, DesignResult, DesignSpace,
                     Objective, ParetoResult, Point, Problem, SearchResult, TrialEvaluator,
                     design_pack, grid_points, non_dominated, objective_map, optimize_design,
                     pack_metrics, pareto_front, search, sensitivity, trial_metrics)
