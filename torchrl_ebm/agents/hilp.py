"""HILP: a Hilbert encoder (latent distance = temporal distance) and a skill-conditioned actor.

Park et al., "Foundation Policies with Hilbert Representations" (HILP, 2024); OGBench's HILP agent.
One update: :class:`~torchrl_ebm.objectives.HilbertRepresentationLoss` (expectile TD on
``V(s, g) = -||phi(s) - phi(g)||``) plus :class:`~torchrl_ebm.objectives.SkillPolicyLoss` (IQL on the
intrinsic reward ``<phi(s') - phi(s), z>`` with an AWR actor), one Adam over all parameters, Polyak
targets stepped before Adam (HILP's order). At test time the skill is
``normalize(phi(goal) - phi(s))`` (``hilp``), or towards HILP-Plan's midpoint subgoal (``hilp_plan``).
"""
from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from torchrl_ebm.agents.base import Agent, OfflineData
from torchrl_ebm.agents.registry import register_agent
from torchrl_ebm.devices import module_device
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.evaluation import latent_descent, latent_maze_distance_correlation, latent_profile, latent_shortcuts
from torchrl_ebm.modules import HilbertEncoder, make_skill_actor, make_skill_critic, make_skill_value
from torchrl_ebm.objectives import ForeachSoftUpdate, HilbertRepresentationLoss, sample_unit_skills, SkillPolicyLoss
from torchrl_ebm.planning import make_hilp_policy, MidpointPlanner
from torchrl_ebm.tasks import OGBenchTask

__all__ = ["HILPAgent"]


@register_agent
class HILPAgent(Agent):
    """HILP's encoder, skill actor, skill critic and value, trained together offline.

    Examples:
        >>> agent = HILPAgent(HILPAgent.make_config({"model": {"hidden": [16]}}), "pointmaze-medium-navigate")
        >>> sorted(agent.method_names)
        ['hilp', 'hilp_plan']
        >>> agent.encoder.latent_dim
        32
    """

    name = "hilp"
    method_names = {"hilp": "HILP", "hilp_plan": "HILP-Plan"}
    soft_update_before_optimizer_step = True  # HILP steps the targets from the pre-update parameters
    stackable = True  # the skills are drawn in prepare(); the losses draw nothing
    progress_metrics = {"hilbert": "loss_hilbert", "actor": "loss_actor"}
    curve_metrics = ("loss_hilbert", "loss_value", "loss_qvalue", "loss_actor", "hilbert/v_mean",
                     "skill/awr_weight_mean")
    # giant mazes: gamma 0.995 for the Hilbert value, the skill critic and the geometric goal offsets
    task_setting_fields = {"discount": ("loss.discount", "loss.skill_discount", "value_goals.discount")}

    @classmethod
    def default_config(cls) -> dict:
        return {
            "name": "hilp",
            # HILP's value-goal mixture (p_currgoal / p_trajgoal / p_randomgoal, geometric offsets)
            "value_goals": {"p_current": 0.0, "p_trajectory": 0.625, "p_random": 0.375, "geometric": True,
                            "discount": 0.99},
            "actor_goals": None,         # the actor is skill-conditioned: no actor goals
            "model": {
                "latent_dim": 32,        # d of the Hilbert space (and of the skills)
                "encoder_ensemble": 2,   # Hilbert encoders phi_k (member 0 is used for skills)
                "critic_ensemble": 2,    # skill critics Q_k (the min is taken)
                "layer_norm": True,      # LayerNorm in the encoder / critic / value hidden layers
                "hidden": [512, 512, 512],  # hidden widths of every network (recipes: the size's)
            },
            "loss": {
                "hilbert_expectile": 0.95,   # tau of the Hilbert value's expectile TD
                "discount": 0.99,            # gamma of the Hilbert value
                "skill_expectile": 0.9,      # tau of the skill value (IQL)
                "skill_discount": 0.99,      # gamma of the skill critic
                "awr_temperature": 10.0,     # AWR inverse temperature beta
                "awr_max_weight": 100.0,     # AWR weight cap
                "tau": 0.005,                # Polyak rate of the target encoder (and of the critic's)
                "skill_tau": None,           # Polyak rate of the target skill critic (null: tau, as HILP)
            },
            "optim": {
                "lr": 3.0e-4,                # one Adam over all parameters, no schedule, no clipping
                "fused": True,               # torch's fused Adam kernel (same update, faster)
            },
            "eval": {
                "planning": False,           # also evaluate HILP-Plan (midpoint planning)
                "planning_states": 50000,    # dataset states searched for midpoints
                "planning_knns": 50,
                "planning_recursions": 3,
                "correlation_states": 20000,  # dataset states for the latent-vs-maze-distance Spearman
            },
        }

    def __init__(self, config: DictConfig, task: OGBenchTask | str, *, data: OfflineData | None = None,
                 device: str | torch.device = "cpu"):
        super().__init__(config, task)
        m, lc = config.model, config.loss
        hidden, d = tuple(m.hidden), int(m.latent_dim)
        ob, act = self.task.observation_dim, self.task.action_dim
        self.encoder = HilbertEncoder(ob, latent_dim=d, num_cells=hidden, ensemble_size=m.encoder_ensemble,
                                      layer_norm=m.layer_norm)
        self.actor = make_skill_actor(ob, d, act, num_cells=hidden)
        critic = make_skill_critic(ob, d, act, num_cells=hidden, ensemble_size=m.critic_ensemble)
        value = make_skill_value(ob, d, num_cells=hidden)
        self.hilbert_loss = HilbertRepresentationLoss(self.encoder, expectile=lc.hilbert_expectile,
                                                      discount=lc.discount)
        self.skill_loss = SkillPolicyLoss(self.actor, critic, value, self.encoder, expectile=lc.skill_expectile,
                                          temperature=lc.awr_temperature, max_weight=lc.awr_max_weight,
                                          discount=lc.skill_discount, skills="from_batch")
        self._skill_tau = float(lc.tau if lc.get("skill_tau") is None else lc.skill_tau)
        for name, rate in (("tau", lc.tau), ("skill_tau", self._skill_tau)):
            if not 0.0 < float(rate) <= 1.0:
                raise OGBenchInputError(f"agent.loss.{name}={rate}: a Polyak rate must be in (0, 1]")
        self.target_updaters = [ForeachSoftUpdate(self.hilbert_loss, tau=lc.tau),
                                ForeachSoftUpdate(self.skill_loss, tau=self._skill_tau)]

    @property
    def soft_update_tau(self) -> float | None:
        """One rate for a seed stack's targets: refused when ``loss.skill_tau`` differs from ``loss.tau``
        (a stack steps every target tensor at one rate)."""
        lc = self.config.loss
        if self._skill_tau != float(lc.tau):
            raise OGBenchInputError(
                f"agent.loss.skill_tau={lc.skill_tau} differs from agent.loss.tau={lc.tau}: a seed stack "
                f"(seeds=[...]) steps every target network at one rate; train the seeds one at a time (seed=<s>)")
        return super().soft_update_tau

    # --- training ------------------------------------------------------------------------
    def prepare(self, batch: TensorDictBase) -> TensorDictBase:
        """Draws the batch's unit skills (HILP ``master``: fresh ones every step)."""
        skills = sample_unit_skills(batch.shape[0], self.encoder.latent_dim, device=batch.device)
        batch.set(self.skill_loss.tensor_keys.skill, skills)
        return batch

    def loss(self, batch: TensorDictBase) -> TensorDictBase:
        return self.hilbert_loss(batch).update(self.skill_loss(batch))

    # --- evaluation ----------------------------------------------------------------------
    def midpoint_planner(self, data: OfflineData) -> MidpointPlanner:
        """HILP-Plan: latents of ``eval.planning_states`` uniformly drawn dataset states."""
        ec, dataset = self.config.eval, data.dataset
        with torch.random.fork_rng():  # drawn from the run's stream without advancing it (later draws unchanged)
            idx = torch.randint(len(dataset), (int(ec.planning_states),))
        with torch.no_grad():
            latents = self.encoder.encode(dataset[idx]["observation"].to(module_device(self.encoder)))
        return MidpointPlanner(latents, num_recursions=ec.planning_recursions, num_knns=ec.planning_knns)

    def policies(self, data, names=None):
        return self._policies(names, lambda: self.midpoint_planner(data))

    def benchmark_policies(self, names=None):
        """HILP-Plan searches ``eval.planning_states`` random latents (the search's cost does not depend on them)."""
        ec = self.config.eval
        latents = lambda: torch.randn(int(ec.planning_states), self.encoder.latent_dim,  # noqa: E731
                                      device=module_device(self.encoder))
        return self._policies(names, lambda: MidpointPlanner(latents(), num_recursions=ec.planning_recursions,
                                                             num_knns=ec.planning_knns))

    def _policies(self, names, make_planner):
        names = names or (["hilp", "hilp_plan"] if self.config.eval.planning else ["hilp"])
        for name in names:
            planner = make_planner() if name == "hilp_plan" else None
            yield name, make_hilp_policy(self.encoder, self.actor, planner=planner)

    def evaluation_extras(self, data: OfflineData, *, seed: int = 0) -> dict:
        dataset = data.dataset
        n = min(int(self.config.eval.correlation_states), len(dataset))
        obs = dataset[torch.randperm(len(dataset))[:n]]["observation"]
        return {"latent_maze_correlation": latent_maze_distance_correlation(self.encoder, obs, self.task),
                "latent_shortcuts": latent_shortcuts(self.encoder, obs, self.task),
                "latent_profile": latent_profile(self.encoder, obs, self.task),
                "latent_descent": latent_descent(self.encoder, obs, self.task)}

    def figures(self, observations, start, goal, layout, settings) -> dict:
        from torchrl_ebm.viz import plot_latent_descent, plot_latent_distance_map, plot_latent_profile

        profile = plot_latent_profile({self.task.name: latent_profile(self.encoder, observations, self.task)},
                                      discount=float(self.config.loss.discount))
        figs = {"latent_distance": plot_latent_distance_map(self.encoder, observations, start, layout),
                "latent_profile": profile}
        goal_cell = layout.xy_to_ij(goal[:2].cpu().numpy())
        try:
            descent = latent_descent(self.encoder, observations, self.task, goal=goal_cell)
        except OGBenchInputError:  # the figures' states hold none in the goal's cell: no such figure
            return figs
        figs["latent_descent"] = plot_latent_descent(descent, layout)
        return figs
