"""The paper's reported numbers as data, their internal audit, and the claims table.

- :mod:`progal.reporting.reported`: every number the artifact reproduces, transcribed from
  the paper's LaTeX source with the line it came from (all labelled "reported").
- :mod:`progal.reporting.audit`: the paper's numbers and definitions checked against each
  other (CAB Total, latency, robustness breakdown, totals, the 3x-4x claim, ...).
- :mod:`progal.reporting.claims`: each quantitative claim of the abstract and the results,
  with a verdict rule fixed before any result of ours is read.
- :mod:`progal.reporting.curves`: the learning curves (validation success per snapshot, the
  training loss logs) collected from the result files.
- :mod:`progal.reporting.robustness`: the perturbation benchmark's tables and figure
  (tab:libero-robustness, tab:robustness_breakdown, tab:failure_modes, fig:libero_robustness)
  collected from its row files and the nominal rollouts.
- :mod:`progal.reporting.results`: the evaluation files (CAB, language ignorance, retrieval,
  latency, nominal success) collected for tab:cab-ambiguity, fig:risk_coverage, tab:core,
  fig:success_LI and tab:latency, a row that says so where a file is missing.
"""
