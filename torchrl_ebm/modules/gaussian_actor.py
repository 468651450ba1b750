"""``GaussianActor``: the project's ``ProbabilisticActor`` over an ``IndependentNormal``, with a direct mean path."""
from __future__ import annotations

from tensordict import TensorDictBase
from tensordict.nn import skip_existing, TensorDictSequential
from tensordict.utils import NestedKey
from torchrl.data import Bounded
from torchrl.envs.utils import exploration_type, ExplorationType
from torchrl.modules import IndependentNormal, ProbabilisticActor

from torchrl_ebm.modules.direct import DirectTensorDictModule

__all__ = ["GaussianActor"]

#: interaction types whose action is the mean of an IndependentNormal (its deterministic sample, mean and mode)
_MEAN_TYPES = (ExplorationType.DETERMINISTIC, ExplorationType.MEAN, ExplorationType.MODE)


class GaussianActor(ProbabilisticActor):
    """A ``ProbabilisticActor`` ``N(loc, diag(scale^2))`` (torchrl's ``IndependentNormal``, no tanh) whose
    parameters come from two :class:`~torchrl_ebm.modules.DirectTensorDictModule`\\ s: ``loc_module``
    (inputs -> ``loc_raw``) and ``scale_module`` (``loc_raw`` -> ``loc``, ``scale``).

    The same module tree, keys, ``state_dict`` and distribution as ``ProbabilisticActor(TensorDictSequential(
    loc_module, scale_module), in_keys=["loc", "scale"], distribution_class=IndependentNormal)``; losses use
    :meth:`get_dist` as with any ``ProbabilisticActor``. One difference, for speed: when the action is the
    distribution's mean (the interaction type is ``DETERMINISTIC``, ``MEAN`` or ``MODE``, or none is set and the
    default, ``DETERMINISTIC``, applies), :meth:`forward` runs the two parameter modules and writes ``loc`` as
    the action, without building the distribution object and the sequence machinery around it (the
    parameter modules run outside ``set_interaction_type``, which they do not read). Why the
    library's path does not serve as is: at a batch-1 decision, building the ``Independent(Normal)`` and
    dispatching through ``ProbabilisticTensorDictSequential`` cost ~0.08 ms, as much as the actor's three
    matmuls (a 0.78 -> 0.70 ms EBM planner decision and 0.23 -> 0.15 ms GCBC on our 2-core machines, one
    thread; ``docs/results.md``). The written tensors are the ones the
    library's path writes (``loc_raw``, ``loc``, ``scale`` and the action; tested equal). Sampling
    (``RANDOM``), ``return_log_prob``, a ``tensordict_out``, keyword tensors (``actor(observation=...)``),
    extra arguments and ``set_skip_existing(True)`` take ``ProbabilisticActor``'s own path.

    Args:
        loc_module: writes ``"loc_raw"``.
        scale_module: reads ``"loc_raw"``, writes ``"loc"`` and ``"scale"``.
        action_dim: the action size (the spec is ``Bounded(-1, 1)``; actions are not clipped here, the env
            clips them).
        action_key: where the action is written.
    """

    def __init__(self, loc_module: DirectTensorDictModule, scale_module: DirectTensorDictModule, action_dim: int, *,
                 action_key: NestedKey = "action"):
        if list(scale_module.in_keys) != ["loc_raw"] or list(scale_module.out_keys) != ["loc", "scale"]:
            raise ValueError(f"scale_module must map 'loc_raw' to ('loc', 'scale'), got {scale_module.in_keys} -> "
                             f"{scale_module.out_keys}")
        super().__init__(
            TensorDictSequential(loc_module, scale_module),
            in_keys=["loc", "scale"],
            out_keys=[action_key],
            spec=Bounded(-1.0, 1.0, shape=(action_dim,)),
            distribution_class=IndependentNormal,
            return_log_prob=False,
        )
        self._action_key = action_key

    def _mean_action(self) -> bool:
        kind = exploration_type()
        if kind is None:
            kind = self.default_interaction_type
        return kind in _MEAN_TYPES

    def forward(self, tensordict: TensorDictBase = None, tensordict_out: TensorDictBase | None = None, **kwargs):
        if tensordict is None:  # keyword tensors: tensordict's dispatch builds the tensordict
            return super().forward(**kwargs)
        library = tensordict_out is not None or kwargs or self.module[-1].return_log_prob or skip_existing()
        if library or not self._mean_action():
            return super().forward(tensordict, tensordict_out, **kwargs)
        loc_module, scale_module = self.module[0]
        tensordict = scale_module(loc_module(tensordict))
        tensordict.set(self._action_key, tensordict.get("loc"))
        return tensordict
