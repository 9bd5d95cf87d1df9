"""The prospective planner pi_slow: instruction -> symbolic sub-goal templates (paper section
3, eq. 1).
"""
