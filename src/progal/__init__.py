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


def _pin_cpu_kernels() -> None:
    """One instruction set for the CPU kernels, whatever the machine offers (issue: another
    CPU moved the last bits of ``first_entropy``, 0.28065869 against the committed 0.28066880).

    PyTorch picks its vectorised ATen kernels, oneDNN's and MKL's code paths by the CPU it
    finds: on a machine with AVX-512 the float reductions run in another order than on the
    AVX2 machine that wrote the committed results. Pinning all three to AVX2 (the committed
    machine's own set; measured there: the same bits pinned and unpinned) makes an AVX-512
    machine compute as that one does, at some speed. MKL's ``MKL_CBWR`` is its conditional
    numerical reproducibility switch. Set before torch is imported, and only where the user has
    not set them (``export ATEN_CPU_CAPABILITY=...`` etc. to choose otherwise), and only on a
    CPU that has AVX2 (read from ``/proc/cpuinfo``: ATen would run AVX2 kernels on a CPU that
    lacks them; elsewhere the libraries keep their own choice, and ``progal verify`` compares
    within its stated tolerance)."""
    import os

    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            has_avx2 = any(line.startswith("flags") and " avx2" in line for line in f)
    except OSError:
        has_avx2 = False
    if not has_avx2:
        return
    for name, value in (
        ("ATEN_CPU_CAPABILITY", "avx2"),
        ("ONEDNN_MAX_CPU_ISA", "AVX2"),
        ("MKL_CBWR", "AVX2"),
    ):
        os.environ.setdefault(name, value)


_pin_cpu_kernels()
