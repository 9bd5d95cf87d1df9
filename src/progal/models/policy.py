"""The interface every registered policy answers (:data:`progal.models.modeling.POLICIES`).

Training and evaluation hold "a policy" without asking which class it is: the ProGAL network
(:class:`progal.models.modeling.ProgalPolicy`) and the monolithic baselines
(:class:`progal.models.baselines.BaseVLA`, :class:`progal.models.baselines.BaseOFT`) differ in
what they read and how they decode an action, and each says so through these methods rather
than through ``isinstance`` checks in the stages above (``tests/test_dispatch.py`` keeps them
out). What a *variant* reads or sweeps is configuration and lives on the config classes
(:mod:`progal.models.configuration`); what a *network* does with its inputs lives here.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

from progal.models.configuration import VariantConfig


class Policy(nn.Module, ABC):
    """A trainable policy: ``forward(batch) -> (loss, loss_dict)``, ``select_action(obs)``,
    and the few calls that prepare it for rows of the training arrays and read its actions.

    ``config`` is the variant's config; the batches are the rows of
    :func:`progal.training.data.policy_inputs` (keys: the config's ``input_keys``, renamed by
    its ``input_renames``).
    """

    config: VariantConfig

    @abstractmethod
    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        """The training loss of a batch and its named parts (logged per step)."""

    @abstractmethod
    def select_action(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One observation (no batch axis) -> ``action_chunk`` (K, 7) and any scores."""

    @abstractmethod
    def predict_chunk(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The action chunk each row of ``batch`` predicts, (B, K, 7) in the controller's
        [-1, 1] (K = 1 for a one-step policy): what ``select_action`` would act on, without the
        scores, for offline checks of the fit (``progal action-fit``)."""

    @abstractmethod
    def prepare(self, arrays: Mapping[str, Any], *, fit_stats: bool) -> None:
        """Make the policy read rows of ``arrays`` (the training arrays or the validation
        demos, :func:`progal.training.data.training_arrays`): the instruction table their
        ``instr_id`` index, where the policy reads one. ``fit_stats``: also set the input
        statistics the network standardises by (buffers saved with the weights, so a rollout
        scales its inputs as training did); only training fits them, an evaluation of a
        loaded checkpoint keeps the stored ones."""

    def batch_lengths(self, data: Mapping[str, torch.Tensor]) -> list[int] | None:
        """One sequence length per row of ``data`` (its training inputs) for length-grouped
        batches (:func:`progal.training.trainer.batches`), or None for plain shuffled ones:
        the default, which every ProGAL variant keeps (its step, about 115 ms at batch 128 on one
        thread, fits its budget, and its results were trained on plain batches)."""
        return None

    def set_instructions(self, texts: list[str]) -> None:
        """The instruction table the batches' ``instr_id`` index (a rollout's: its episode's
        one instruction). A no-op by default: a policy that reads the sentence embedding L of
        each row (the ProGAL variants) keeps no table."""

    def entity_scorer(self) -> str | None:
        """How the policy scores GSM entities for entity retrieval (tab:core,
        :mod:`progal.evaluation.retrieval`): ``"SACA logits"``, ``"attention mass"`` (the
        instruction's attention on an entity's patches), or None when it has no entity score."""
        return None
