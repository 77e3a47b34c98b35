"""Analysis of sweep datasets: coexistence tables over (T, M), the critical point or its
refusal, interface and thermal summaries, figures, and the report.

    tables    coexistence_table, mean_histogram, interface_table, thermal_summary, the exact
              van der Waals reference
    critical  estimate_critical_point / critical_point_fits (refused where the data cannot
              support a fit)
    shift_with_M  shift_with_M: whether M moves the bulk densities beyond their errors;
              pair_sweeps (join_tables), the reference M of one sweep (coexistence table)
              against the M of another
    figures   phase diagram, histograms, width against M, tension
    report    analyze: every table, figure, derived.nc, summary.txt and report.md
"""

from warpvdw.analysis.critical import (
                                     CriticalPointFit,
                                     critical_point_fits,
                                     estimate_critical_point,
)
from warpvdw.analysis.report import analyze, format_estimate, summary_lines
from warpvdw.analysis.shift_with_M import join_tables, pair_sweeps, shift_with_M
from warpvdw.analysis.tables import (
                                     STATUS_VALUES,
                                     VAPOUR_RESOLUTION,
                                     VAPOUR_STATUS_VALUES,
                                     coexistence_table,
                                     exact_binodal,
                                     exact_critical_point,
                                     exact_spinodal,
                                     fit_interface_width,
                                     histogram_peaks,
                                     interface_table,
                                     mean_histogram,
                                     thermal_summary,
)

__all__ = ["STATUS_VALUES", "VAPOUR_RESOLUTION", "VAPOUR_STATUS_VALUES", "CriticalPointFit",
           "analyze", "coexistence_table", "critical_point_fits", "estimate_critical_point",
           "exact_binodal", "exact_critical_point", "exact_spinodal", "fit_interface_width",
           "format_estimate", "histogram_peaks", "interface_table", "join_tables",
           "mean_histogram", "pair_sweeps", "shift_with_M", "summary_lines", "thermal_summary"]
