"""SACA, pi_fast, the GAC loss, the baselines and the ablation variants (paper section 3; SPEC
section 4).
"""
