"""The agent interface: what an offline goal-conditioned agent defines, and what the trainer and recipes call."""
from __future__ import annotations

import abc
import fnmatch
import functools
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn

from torchrl_ebm.data import GoalConditionedReplayBuffer, GoalSampling, OGBenchExperienceReplay
from torchrl_ebm.tasks import OGBenchTask, get_task

__all__ = ["Agent", "OfflineData", "goal_sampling_from_config"]


@dataclass
class OfflineData:
    """A task's dataset as an agent sees it: the training split (for candidate states, HILP-Plan's
    subgoals, ...) and the goal-conditioned train / validation buffers built with the agent's goal
    sampling. ``dataset`` is opened lazily (an evaluation that needs no dataset states never opens it).

    Args:
        task: the OGBench task.

    Keyword Args:
        data_dir: folder of the ``.npz`` files (default ``~/.ogbench/data``).
        cache_dir: memmap cache folder (default ``~/.cache/torchrl/ogbench``).
        generate_if_missing: collect the dataset locally when its files are absent.
        buffers: ``(train, val)`` :class:`~torchrl_ebm.data.GoalConditionedReplayBuffer` (None for
            evaluation only).
    """

    task: OGBenchTask
    data_dir: str | None = None
    cache_dir: str | None = None
    generate_if_missing: bool = False
    buffers: tuple[GoalConditionedReplayBuffer, GoalConditionedReplayBuffer] | None = field(default=None, repr=False)

    def split(self, split: str) -> OGBenchExperienceReplay:
        return OGBenchExperienceReplay(self.task.name, split=split, data_dir=self.data_dir, root=self.cache_dir,
                                       generate_if_missing=self.generate_if_missing)

    @functools.cached_property
    def dataset(self) -> OGBenchExperienceReplay:
        """The training split."""
        return self.split("train")

    @property
    def train_buffer(self) -> GoalConditionedReplayBuffer:
        return self._buffers()[0]

    @property
    def val_buffer(self) -> GoalConditionedReplayBuffer:
        return self._buffers()[1]

    def _buffers(self):
        if self.buffers is None:
            raise RuntimeError("this OfflineData was made for evaluation: it has no training buffers")
        return self.buffers

    @classmethod
    def for_training(cls, task: OGBenchTask | str, *, batch_size: int, goal_sampling: dict, data_dir=None,
                     cache_dir=None, generate_if_missing: bool = True) -> OfflineData:
        """Opens the train and val splits and wraps each in a goal-conditioned buffer
        (``goal_sampling``: :class:`~torchrl_ebm.data.GoalConditionedReplayBuffer` keyword arguments)."""
        data = cls(get_task(task), data_dir, cache_dir, generate_if_missing)
        val = data.split("val")
        data.buffers = tuple(GoalConditionedReplayBuffer(storage=ds.storage, batch_size=batch_size, **goal_sampling)
                             for ds in (data.dataset, val))
        return data


def goal_sampling_from_config(goals: DictConfig | dict | None) -> GoalSampling | None:
    """A :class:`~torchrl_ebm.data.GoalSampling` from its config fields (None stays None)."""
    if goals is None:
        return None
    return GoalSampling(**(OmegaConf.to_container(goals) if OmegaConf.is_config(goals) else dict(goals)))


class Agent(nn.Module, metaclass=abc.ABCMeta):
    """An offline goal-conditioned agent: its networks, LossModules, optimizer, target updates,
    goal sampling, evaluation policies and save format, built from one config.

    A subclass is one file in ``torchrl_ebm/agents/`` (or any importable module) decorated with
    :func:`~torchrl_ebm.agents.register_agent`; :class:`~torchrl_ebm.trainers.OfflineTrainer`
    trains it, and the recipes find it by name. It defines:

    - ``name`` and :meth:`default_config` (every field, one comment each; the recipes' config file
      binds the size-dependent ones);
    - ``__init__(config, task, *, data=None, device="cpu")``: builds the networks and losses
      (``data`` is given when training: an agent may derive state from the dataset, e.g.
      candidate latents; the trainer moves the agent to ``device`` afterwards);
    - :meth:`goal_sampling`: which goals its buffers attach (value / actor goals, target offset);
    - :meth:`prepare` (per-step random draws and frozen encodings, outside autocast and outside
      a seed-stack's vmap) and :meth:`loss` (the ``loss_*`` terms and detached diagnostics);
    - :meth:`make_optimizer` (default: one Adam from ``config.optim``), ``target_updaters``
      (stepped by :meth:`soft_update`, tau ``config.loss.tau``) and ``soft_update_before_optimizer_step``;
    - :meth:`policies`: the evaluation policies, TensorDictModules reading ``observation`` and
      ``goal`` and writing ``action``, by method name (``method_names`` labels them in tables);
    - :meth:`evaluation_extras`: anything else its final evaluation reports.

    Its ``state_dict`` is its save format (:func:`~torchrl_ebm.agents.save_agent` adds the name,
    config and task). ``requires`` names the config fields that point at another agent's model
    file (the energy model needs a trained HILP encoder and actor). ``loss`` and ``policies`` are
    abstract: a subclass without them cannot be built.
    """

    name: ClassVar[str] = ""
    #: labels of the evaluation methods in tables and reports
    method_names: ClassVar[dict[str, str]] = {}
    #: ``{config field: agent name}`` of the trained agents this one builds on
    requires: ClassVar[dict[str, str]] = {}
    #: step the target networks from the pre-update parameters, before the optimizer step (HILP's and
    #: OGBench's order: its ``target_update`` reads the parameters the gradient was taken at), or after it
    soft_update_before_optimizer_step: ClassVar[bool] = False
    #: the loss draws no random numbers once :meth:`prepare` has run (several seeds can be vmapped)
    stackable: ClassVar[bool] = False
    #: config fields that only change evaluation (a run may be resumed with other values)
    evaluation_fields: ClassVar[tuple[str, ...]] = ("eval",)
    #: metrics shown in the progress bar
    progress_metrics: ClassVar[dict[str, str]] = {}
    #: logged scalars drawn as the agent's learning curves
    curve_metrics: ClassVar[tuple[str, ...]] = ()
    #: ``{setting: config fields}``: where the per-task settings of ``task_settings.yaml`` go
    #: (e.g. ``{"discount": ("loss.discount", "value_goals.discount")}``); empty: none apply
    task_setting_fields: ClassVar[dict[str, tuple[str, ...]]] = {}

    def __init__(self, config: DictConfig, task: OGBenchTask | str, *, data: OfflineData | None = None,
                 device: str | torch.device = "cpu"):
        super().__init__()
        self.config = config
        self.task = get_task(task)
        self.step = 0  # the training step of a loaded model
        self.target_updaters: list = []  # SoftUpdate objects (not modules), stepped by soft_update()

    @classmethod
    def from_saved(cls, config: DictConfig, task: str, extras: dict, device: str | torch.device = "cpu") -> Agent:
        """An untrained agent of the saved one's structure (its ``state_dict`` is loaded next)."""
        return cls(config, task, device=device)

    @classmethod
    def for_benchmark(cls, config: DictConfig, task: OGBenchTask | str, size: DictConfig) -> Agent:
        """An untrained agent for timing its update on synthetic batches (no dataset, no model files)."""
        return cls(config, task)

    # --- config --------------------------------------------------------------------------
    @classmethod
    def default_config(cls) -> dict:
        """Every config field with its default (a plain nested dict)."""
        return {"name": cls.name}

    @classmethod
    def make_config(cls, overrides: dict | DictConfig | None = None) -> DictConfig:
        """:meth:`default_config` with ``overrides`` merged in (unknown fields are refused)."""
        from torchrl_ebm.agents.registry import merge_config

        return merge_config(cls, overrides)

    @classmethod
    def task_settings(cls, task: OGBenchTask | str) -> dict[str, Any]:
        """``{dotted config field: value}`` that OGBench's per-task rules (``task_settings.yaml``, its
        ``hyperparameters.sh``) give this agent on ``task``, through :attr:`task_setting_fields`.

        Examples:
            >>> from torchrl_ebm.agents import get_agent
            >>> get_agent("gcivl").task_settings("pointmaze-giant-stitch")["loss.discount"]
            0.995
        """
        from torchrl_ebm.agents.registry import task_setting_rules

        name = get_task(task).settings_name
        out: dict[str, Any] = {}
        for rule in task_setting_rules():
            if not any(fnmatch.fnmatchcase(name, pattern) for pattern in rule["tasks"]):
                continue
            settings = {**rule.get("all", {}), **rule.get("agents", {}).get(cls.name, {})}
            for setting, value in settings.items():
                for target in cls.task_setting_fields.get(setting, ()):
                    if isinstance(value, dict):
                        out.update({f"{target}.{k}": v for k, v in value.items()})
                    else:
                        out[target] = value
        return out

    @classmethod
    def filter_task_settings(cls, settings: dict[str, Any], config: DictConfig) -> dict[str, Any]:
        """The task settings that apply to this config (e.g. GCIQL's per-dataset alpha is a DDPG+BC
        weight: not for its AWR variant). Default: all."""
        return settings

    @classmethod
    def goal_sampling(cls, config: DictConfig) -> dict[str, Any]:
        """:class:`~torchrl_ebm.data.GoalConditionedReplayBuffer` keyword arguments for this agent."""
        return {"value_goals": goal_sampling_from_config(config.get("value_goals")),
                "actor_goals": goal_sampling_from_config(config.get("actor_goals"))}

    @classmethod
    def resolve_task(cls, config: DictConfig) -> str | None:
        """The task an agent config implies when the run names none (e.g. that of a required model)."""
        return None

    # --- training ------------------------------------------------------------------------
    def prepare(self, batch: TensorDictBase) -> TensorDictBase:
        """Per-step work outside autocast and outside vmap: random draws, frozen encodings."""
        return batch

    @abc.abstractmethod
    def loss(self, batch: TensorDictBase) -> TensorDictBase:
        """``loss_*`` terms (summed by the trainer) and detached diagnostics."""

    def validation_loss(self, batch: TensorDictBase) -> TensorDictBase:
        """The loss on a validation batch (no gradient is taken from it)."""
        with torch.no_grad():
            return self.loss(batch)

    def make_optimizer(self, params=None) -> torch.optim.Optimizer:
        """The optimizer over this agent's trainable parameters (or over ``params``, e.g. a seed stack's):
        by default one Adam with ``config.optim.lr`` (and ``config.optim.fused``), HILP's and OGBench's."""
        oc = self.config.optim
        params = list(self.parameters() if params is None else params)
        return torch.optim.Adam(params, lr=oc.lr, fused=bool(oc.get("fused", False)))

    @property
    def soft_update_tau(self) -> float | None:
        """tau of the Polyak target update: ``config.loss.tau`` (None: no ``target_updaters``)."""
        return float(self.config.loss.tau) if self.target_updaters else None

    def soft_update(self) -> None:
        """One Polyak step of every target network: each of ``target_updaters`` (torchrl ``SoftUpdate``)."""
        for updater in self.target_updaters:
            updater.step()

    # --- evaluation ----------------------------------------------------------------------
    @abc.abstractmethod
    def policies(self, data: OfflineData, names: list[str] | None = None) -> Iterator[tuple[str, TensorDictModuleBase]]:
        """``(method name, policy)`` pairs, built lazily in order (``names``: only these; default:
        every method the agent evaluates by default)."""

    def policy(self, name: str | None = None, data: OfflineData | None = None) -> TensorDictModuleBase:
        """One evaluation policy (default: the first of :attr:`method_names`)."""
        from torchrl_ebm.errors import OGBenchInputError

        name = name or next(iter(self.method_names))
        if name not in self.available_methods():
            raise OGBenchInputError(f"agent {self.name!r} has no policy {name!r}: expected one of "
                                    f"{self.available_methods()}")
        return dict(self.policies(data if data is not None else OfflineData(self.task), [name]))[name]

    def benchmark_policies(self, names: list[str] | None = None) -> Iterator[tuple[str, TensorDictModuleBase]]:
        """The :meth:`policies` of an untrained agent (:meth:`for_benchmark`) built without a dataset, for
        timing: an agent whose policies read the data overrides this with stand-ins of the same cost."""
        return self.policies(OfflineData(self.task), names)

    def available_methods(self) -> list[str]:
        return list(self.method_names)

    def evaluation_extras(self, data: OfflineData, *, seed: int = 0) -> dict:
        """Extra final-evaluation results (representation quality, basin statistics, ...)."""
        return {}

    def figures(self, observations: torch.Tensor, start: torch.Tensor, goal: torch.Tensor, layout,
                settings: DictConfig) -> dict:
        """Matplotlib figures of the trained agent on dataset ``observations`` and one start/goal pair."""
        return {}

    def extra_results(self) -> dict:
        """Entries added to the run's ``results.json`` (e.g. the learned step size)."""
        return {}

    def saved_extras(self) -> dict:
        """Non-tensor facts saved beside the state dict (e.g. the radius the planner needs)."""
        return {}

    def load_extras(self, extras: dict) -> None:
        pass
