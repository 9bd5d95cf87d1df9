"""progal: a ManiSkill3 replication of ProGAL-VLA.

The architecture of the paper (section 3) maps onto the subpackages:

- ``envs``: the tabletop scenes, the four LIBERO-style suites, the scripted expert,
  the perturbation suite and the Custom Ambiguity Benchmark (paper section 5.2);
- ``perception``: the Detector interface and the Grounded State Module (GSM);
- ``planning``: the prospective planner pi_slow (instruction -> symbolic template);
- ``models``: SACA, pi_fast, the GAC loss and every baseline and ablation variant;
- ``training``: behaviour cloning with L_total = L_action + lambda * L_GAC;
- ``evaluation``: rollouts, metrics, tables;
- ``theory``: the MI estimators and the checks of Prop. 1, Thm. 1 and Prop. 2;
- ``workflow``: the registry of tables and figures that the Snakemake workflow builds.
"""

__version__ = "0.1.0"
