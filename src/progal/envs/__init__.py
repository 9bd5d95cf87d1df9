"""ManiSkill3 tasks (the four suites), objects, instructions, the scripted expert,
demonstrations, perturbations and the Custom Ambiguity Benchmark (paper section 5.2).
"""
