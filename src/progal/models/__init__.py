"""SACA, pi_fast, the GAC loss, the baselines and the ablation variants (paper section 3;
the ablations of section 5.3).
"""
