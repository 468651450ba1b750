"""Online fine-tuning of the energy planner's skill actor and energy model under torchrl's ``Trainer``.

The offline trainer (:class:`~torchrl_ebm.trainers.OfflineTrainer`) learns from a fixed dataset. Here the
data come from the planner itself: a torchrl :class:`~torchrl.collectors.Collector` runs the trained
energy planner (:class:`~torchrl_ebm.planning.RefinementActor`, exploring: the skill actor samples), a
:class:`~torchrl_ebm.data.GoalConditionedReplayBuffer` on the growing storage relabels goals and
k-step targets exactly as offline, and :class:`torchrl.trainers.Trainer` with its hooks runs the
loop: :class:`~torchrl.trainers.ReplayBufferTrainer` (extend with each batch, sample each optim step),
a ``process_optim_batch`` hook (HILP's skills and the frozen encoder's latents, the agents'
``prepare``), one loss module (HILP's skill-policy loss + the energy-shaping loss), and an
optimization stepper that keeps HILP's target-update order (:class:`PreUpdateTargetStepper`: after
the forward, before the optimizer, so the targets move towards the pre-update parameters as offline;
``TargetNetUpdaterHook.register`` would put the update on ``post_steps``, after all optimizer steps of
a batch, and the trainer's ``optimizer`` / ``post_loss`` hook stages are deprecated in torchrl 0.14).
The Hilbert encoder stays frozen; the skill actor, its critic and value, the energy and its step size
are trained. Gradient clipping is off (HILP has none).
"""
from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage
from torchrl.envs import EnvCreator
from torchrl.objectives import LossModule
from torchrl.record.loggers import CSVLogger
from torchrl.trainers import ReplayBufferTrainer, Trainer
from torchrl.trainers.trainers import OptimizationStepper

from torchrl_ebm.agents import load_agent
from torchrl_ebm.agents.ebm import EBMAgent
from torchrl_ebm.data import GoalConditionedReplayBuffer
from torchrl_ebm.envs import make_ogbench_env
from torchrl_ebm.errors import OGBenchInputError

__all__ = ["OnlineFineTuneLoss", "PreUpdateTargetStepper", "make_online_trainer"]


class OnlineFineTuneLoss(LossModule):
    """HILP's skill-policy loss (actor, critic, value) and the energy-shaping loss of one energy
    agent, as one module for :class:`torchrl.trainers.Trainer` (its ``loss_*`` terms are summed)."""

    def __init__(self, agent: EBMAgent):
        super().__init__()
        self.agent = agent

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = self.agent.hilp.skill_loss(tensordict)
        return out.update(self.agent.loss_module(tensordict))


class PreUpdateTargetStepper(OptimizationStepper):
    """One optimization step in HILP's order: the loss, then the Polyak target update (towards the
    parameters the loss was computed with), then backward and Adam. torchrl's
    ``DefaultOptimizationStepper`` has no target update and ``TargetNetUpdaterHook`` runs after the
    optimizer steps (``post_steps``), hence this stepper (the ``Trainer``'s API for custom steps)."""

    def __init__(self, optimizer: torch.optim.Optimizer, target_updater):
        self.optimizer, self.target_updater = optimizer, target_updater

    def step(self, trainer: Trainer, sub_batch: TensorDictBase) -> TensorDictBase:
        losses = trainer.compute_loss(sub_batch)
        self.target_updater.step()  # before the optimizer step: the pre-update parameters
        self.optimizer.zero_grad(set_to_none=True)
        sum(v for k, v in losses.items() if k.startswith("loss_")).backward()
        self.optimizer.step()
        return losses.detach()

    def state_dict(self) -> dict:
        return {"optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state_dict: dict) -> None:
        self.optimizer.load_state_dict(state_dict["optimizer"])


def make_online_trainer(ebm_model: str | Path, *, task_id: int = 1, frames_per_batch: int = 1000,
                        total_frames: int = 100_000, optim_steps_per_batch: int = 100, batch_size: int = 256,
                        buffer_size: int = 100_000, lr: float = 3e-5, max_episode_steps: int | None = None,
                        log_dir: str | Path | None = None, seed: int = 0) -> tuple[Trainer, EBMAgent]:
    """A :class:`torchrl.trainers.Trainer` fine-tuning ``ebm_model``'s skill actor and energy online on
    the planner's own rollouts of evaluation task ``task_id`` (see the module docstring). Returns the
    trainer and the agent it trains; ``trainer.train()`` runs it, ``save_agent`` saves the result."""
    agent = load_agent(ebm_model).train()
    if not isinstance(agent, EBMAgent):
        raise OGBenchInputError(f"{ebm_model}: an energy-model file is needed (agent ebm), got {agent.name!r}")
    hilp = agent.hilp
    torch.manual_seed(seed)
    hilp.requires_grad_(False)  # the Hilbert encoder stays frozen ...
    for module in (hilp.actor, hilp.skill_loss.qvalue_network_params, hilp.skill_loss.value_network_params):
        module.requires_grad_(True)  # ... the skill actor, its critic and value are fine-tuned
    hilp.skill_loss.target_qvalue_network_params.requires_grad_(False)
    params = [p for p in hilp.skill_loss.parameters() if p.requires_grad] + list(agent.energy.parameters())
    optimizer = torch.optim.Adam([{"params": params, "lr": lr}, {"params": [agent.loss_module.log_alpha], "lr": lr}])
    policy = agent.policy(agent.name)  # the energy planner + the skill actor
    make_env = EnvCreator(lambda: make_ogbench_env(agent.task, task_id=task_id, seed=seed,
                                                   max_episode_steps=max_episode_steps))
    collector = Collector(make_env, policy, frames_per_batch=frames_per_batch, total_frames=total_frames,
                          auto_register_policy_transforms=False)
    if buffer_size < total_frames:  # a full buffer overwrites rows: trajectories would no longer be contiguous
        raise OGBenchInputError(f"buffer_size={buffer_size} < total_frames={total_frames}: the goal relabelling "
                                f"needs every collected trajectory kept whole")
    # the energy model's own goals and k-step targets (the skill loss reads no goal)
    buffer = GoalConditionedReplayBuffer(storage=LazyTensorStorage(buffer_size), batch_size=batch_size,
                                         **type(agent).goal_sampling(agent.config))
    logger = CSVLogger(exp_name="online", log_dir=str(log_dir)) if log_dir is not None else None
    # HILP's order: the skill critic's target moves before Adam, towards the parameters the loss saw
    stepper = PreUpdateTargetStepper(optimizer, hilp.target_updaters[1])
    trainer = Trainer(collector=collector, total_frames=total_frames, frame_skip=1,
                      optim_steps_per_batch=optim_steps_per_batch, loss_module=OnlineFineTuneLoss(agent),
                      optimization_stepper=stepper, logger=logger, clip_grad_norm=False, progress_bar=False,
                      log_interval=frames_per_batch)
    # ReplayBufferTrainer's extend / sample stages; its register() also hooks a priority update on the
    # deprecated post_loss stage, which a uniform buffer does not need
    rb_hook = ReplayBufferTrainer(buffer, batch_size=batch_size, flatten_tensordicts=True)
    trainer.register_op("batch_process", rb_hook.extend)
    trainer.register_op("process_optim_batch", rb_hook.sample)
    trainer.register_module("replay_buffer", rb_hook)

    def prepare(batch: TensorDictBase) -> TensorDictBase:  # skills and frozen latents, outside the loss
        return agent.prepare(hilp.prepare(batch))

    trainer.register_op("process_optim_batch", prepare)
    return trainer, agent
