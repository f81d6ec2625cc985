"""The paper's flying-space analysis (Sec. III-IV): sweep, grid method, refits, heave, figures.

``twin analyze`` sweeps the UAV position over dx in [0, 60] m and dy in (0, 60] m (0.5 m
steps) and, per position, finds the slack, minimum-tension and heave-robust (5, 10, 20 %)
tether lengths as *continuous optima* from :mod:`twin.physics.catenary` (root finding to
rounding, not grid points), with the tension T_B at the UAV and the angles alpha (boat) and
beta (UAV) at each. Alongside, it repeats the paper's *grid method* (480 lengths from taut to
a maximum that captures the minimum-tension length, Sec. III.A) to show how much the grid
moves each result. It collapses the data onto r = dx/dy, refits the paper's polynomials
(Tables I-III), compares them with the published ones, finds the offset ratio that maximises
heave tolerance, checks the paper's claims and draws Figs. 4-9.

Modules: :mod:`~twin.analysis.sweep` (positions, optima, grid method, heave),
:mod:`~twin.analysis.fits` (refits, comparison with the paper, claims),
:mod:`~twin.analysis.pipeline` (:func:`analyse`), :mod:`~twin.analysis.figures`,
:mod:`~twin.analysis.report` (Markdown and rich tables) and :mod:`~twin.commands.analysis`.
Every public name is importable from ``twin.analysis`` itself.
"""

from twin.analysis.figures import (
    FIGURES,
    draw_figures,
    figure_heave,
    figure_shapes,
    figure_tension_vs_length,
    figure_vs_offset,
)
from twin.analysis.fits import (
    coefficient_error_ulp,
    compare_fit,
    condition_key,
    fit_data,
    grid_effect,
    printed_decimals,
    refit_all,
    samples,
    subset_search,
    taut_crossing,
)
from twin.analysis.pipeline import analyse
from twin.analysis.report import (
    FIT_HEADER,
    GRID_HEADER,
    OPTIMUM_HEADER,
    fit_rows,
    grid_rows,
    markdown,
    optimum_rows,
    print_tables,
)
from twin.analysis.results import Analysis, Report
from twin.analysis.sweep import (
    CONDITIONS,
    GRID_LENGTHS,
    GRID_SPAN,
    LIMITS,
    PAPER_CLAIM_DX,
    PAPER_CLAIM_HEAVE,
    PAPER_R_OPT,
    SECTION_DY,
    GridResult,
    Optima,
    continuous_optima,
    fit_margin,
    flying_space,
    grid_method,
    grid_top,
    heave_at_robust,
    optimum_ratio,
    rob,
    slack_height,
)

__all__ = [
    "CONDITIONS",
    "FIGURES",
    "FIT_HEADER",
    "GRID_HEADER",
    "GRID_LENGTHS",
    "GRID_SPAN",
    "LIMITS",
    "OPTIMUM_HEADER",
    "PAPER_CLAIM_DX",
    "PAPER_CLAIM_HEAVE",
    "PAPER_R_OPT",
    "SECTION_DY",
    "Analysis",
    "GridResult",
    "Optima",
    "Report",
    "analyse",
    "coefficient_error_ulp",
    "compare_fit",
    "condition_key",
    "continuous_optima",
    "draw_figures",
    "figure_heave",
    "figure_shapes",
    "figure_tension_vs_length",
    "figure_vs_offset",
    "fit_data",
    "fit_margin",
    "fit_rows",
    "flying_space",
    "grid_effect",
    "grid_method",
    "grid_rows",
    "grid_top",
    "heave_at_robust",
    "markdown",
    "optimum_ratio",
    "optimum_rows",
    "print_tables",
    "printed_decimals",
    "refit_all",
    "rob",
    "samples",
    "slack_height",
    "subset_search",
    "taut_crossing",
]
