"""Behaviour cloning: L_total = L_action + lambda * L_GAC (paper eq. 8-10), checkpoints and
resume.
"""
