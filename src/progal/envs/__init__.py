"""ManiSkill3 tasks (the four suites), objects, instructions, the scripted expert,
demonstrations, perturbations and the Custom Ambiguity Benchmark (SPEC sections 2, 3, 5).
"""
