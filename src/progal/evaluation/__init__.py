"""Closed-loop rollouts, metrics (SPEC section 6) and the tables."""
