"""Closed-loop rollouts, the metrics of the paper's tables, and the tables."""
