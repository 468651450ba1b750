"""The energy planner: a transition energy shaped into a basin on a frozen, trained HILP agent.

The energy ``E(z, z')`` (:class:`~torchrl_ebm.modules.TransitionEnergy`) is trained with
:class:`~torchrl_ebm.objectives.EnergyShapingLoss` on latents of the HILP encoder (frozen): a few
refinement steps on ``E(z_t, x) + E(x, z_goal)`` from ``z_t`` must land on the latent k steps ahead.
Part of each batch gets random goals with value-guided targets
(:class:`~torchrl_ebm.data.ValueGuidedRelabel`; ``relabel.p_random: 0`` is the paper's
same-trajectory goals only). At test time :class:`~torchrl_ebm.planning.EnergyPlanner` refines the
next latent target every step and HILP's skill actor moves towards it (``ebm``); ``hilp`` is the
HILP policy of the same encoder and actor, on the same episodes.
"""
from __future__ import annotations

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase

from torchrl_ebm.agents.base import Agent, OfflineData
from torchrl_ebm.agents.hilp import HILPAgent
from torchrl_ebm.agents.registry import file_digest, load_agent, read_agent_file, register_agent
from torchrl_ebm.data import ValueGuidedRelabel
from torchrl_ebm.devices import module_device
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.evaluation import basin_statistics
from torchrl_ebm.modules import TransitionEnergy
from torchrl_ebm.objectives import EnergyShapingLoss
from torchrl_ebm.planning import EnergyPlanner, make_hilp_policy, RefinementActor
from torchrl_ebm.tasks import OGBenchTask

__all__ = ["EBMAgent", "resolve_goal_radius"]


def resolve_goal_radius(setting, target_radius: float | None) -> float | None:
    """``planner.goal_radius``: ``"auto"`` = the k-step target radius (None if unknown), null = off, or a number."""
    if setting is None:
        return None
    if setting == "auto":
        return target_radius
    try:
        return float(setting)
    except (TypeError, ValueError) as err:
        raise OGBenchInputError(f"goal_radius must be 'auto', null or a number, got {setting!r}") from err


@register_agent
class EBMAgent(Agent):
    """The transition energy and its planner on top of a trained :class:`~torchrl_ebm.agents.HILPAgent`.

    ``hilp_checkpoint`` (required when training) is the HILP model file; its encoder and actor are
    frozen submodules (``hilp``), saved with the energy model, so an energy model file is
    self-contained. The file's sha256 is recorded (a pipeline never reuses an energy model on a
    retrained HILP model).
    """

    name = "ebm"
    method_names = {"ebm": "EBM planner"}
    requires = {"hilp_checkpoint": "hilp"}
    evaluation_fields = ("eval", "planner", "compile")
    progress_metrics = {"dist": "ebm/final_distance_fresh", "cos": "ebm/direction_cosine"}
    task_setting_fields = {"discount": ("value_goals.discount",)}  # giant mazes: longer geometric goal offsets
    curve_metrics = ("loss_refine", "ebm/final_distance_fresh", "ebm/direction_cosine", "ebm/alpha", "ebm/energy_gap")

    @classmethod
    def default_config(cls) -> dict:
        return {
            "name": "ebm",
            "hilp_checkpoint": None,     # the trained HILP model file (hilp_model.pt); required for training
            # z_goal: a later state of the same trajectory (geometric, gamma 0.99)
            "value_goals": {"p_current": 0.0, "p_trajectory": 1.0, "p_random": 0.0, "geometric": True,
                            "discount": 0.99},
            "target_offset": 25,         # k: z_target is the latent k steps ahead (paper: "next-step", k = 1;
                                         # 25 was best in our sweep over {1, 5, 25}, docs/results.md)
            "cap_target_at_goal": True,  # a goal nearer than k steps is the target itself
            "relabel": {                 # value-guided random goals (ValueGuidedRelabel, docs/ebm.md)
                "p_random": 0.5,         # rows whose goal is a random dataset state, target = value-guided subgoal
                                         # (0: the paper's same-trajectory goals only)
                "radius": None,          # latent radius of those targets; None: radius_quantile of the k-step pairs
                "radius_quantile": 0.9,
                "candidates": 10000,     # dataset states searched for subgoals
                "knns": 50,
                "max_recursions": 4,
            },
            "model": {"energy_hidden": [256, 256]},  # hidden widths of E (spectral-norm SiLU MLP)
            "loss": {
                "alpha_init": 1.0,           # initial refinement step size (learned)
                "step_size_spread": 2.0,     # per-row alpha log-uniform in [alpha/s, alpha*s]
                "min_steps": 2,              # refinement steps per iteration ~ U{min..max}
                "max_steps": 3,
                "langevin_noise": 0.0,       # max Langevin std (randomised per iteration in [0, max])
                "init_noise": 0.1,           # std of the initial candidate around z_t
                "loss_on": "all",            # all | final: which iterates are penalised
                "composed_in_training": True,  # refine on E(z_t, x) + E(x, z_goal) (else E(z_t, x))
                "detach_between_steps": False,
                "replay_fraction": 0.5,      # rows per batch restarted from stored refined candidates
                "replay_capacity": 4096,
                "contrastive_coef": 0.0,
                "energy_reg_coef": 0.0,
            },
            "optim": {
                "lr": 3.0e-4,
                "fused": True,
                "alpha_lr": 1.0e-2,          # log-alpha learns faster than the network (EBT's lr multiplier)
            },
            "compile": True,                 # torch.compile the energy's analytic input gradient (~20 s once)
            "planner": {
                "steps": 1,                  # refinement steps per decision (best of {1, 3, 10}, docs/results.md)
                "step_size": None,           # None: the learned alpha
                "goal_radius": "auto",       # a goal this near is its own subgoal; auto: the k-step target radius
            },
            "eval": {
                "compare_hilp": True,        # also evaluate the HILP policy on the same episodes
                "basin_states": 1024,        # validation states for the basin statistics (16 starts each)
                "basin_init_noise": 1.0,     # std of the starts around z_t (one env step is about 1 latent unit)
                "basin_steps": [3, 20],
            },
        }

    @classmethod
    def goal_sampling(cls, config: DictConfig) -> dict:
        return {**super().goal_sampling(config), "target_offset": config.target_offset,
                "cap_target_at_goal": config.cap_target_at_goal}

    @classmethod
    def resolve_task(cls, config: DictConfig) -> str | None:
        return read_agent_file(_hilp_path(config))["task"] if config.hilp_checkpoint else None

    def __init__(self, config: DictConfig, task: OGBenchTask | str, *, data: OfflineData | None = None,
                 device: str | torch.device = "cpu", hilp: HILPAgent | None = None):
        super().__init__(config, task)
        self.hilp_digest = None
        if hilp is None:  # training: the HILP model file
            path = _hilp_path(config)
            hilp = load_agent(path, device=device).train()
            self.hilp_digest = file_digest(path)
        if hilp.task.name != self.task.name:
            raise OGBenchInputError(f"{config.hilp_checkpoint}: HILP model of {hilp.task.name}, not {self.task.name}")
        self.hilp = hilp.requires_grad_(False)  # frozen: never trained here
        encoder = self.hilp.encoder
        self._encode = encoder.joint_latent_module(["observation", "target_observation", "goal"],
                                                   ["latent", "target_latent", "goal_latent"])
        self.relabel = None
        self.target_radius = None
        if data is not None:
            self.relabel, self.target_radius = self._make_relabel(data)
            if self.relabel is not None:
                print(f"value-guided relabelling: p_random={self.relabel.p_random}, radius={self.relabel.radius:.2f}")
        self.energy = TransitionEnergy(encoder.latent_dim, num_cells=tuple(config.model.energy_hidden)).to(device)
        lc = config.loss
        # built after the energy is on its device: the candidate replay buffer lives there
        self.loss_module = EnergyShapingLoss(
            self.energy, alpha_init=lc.alpha_init, step_size_spread=lc.step_size_spread, min_steps=lc.min_steps,
            max_steps=lc.max_steps, langevin_noise=lc.langevin_noise, init_noise=lc.init_noise, loss_on=lc.loss_on,
            composed_in_training=lc.composed_in_training, detach_between_steps=lc.detach_between_steps,
            replay_fraction=lc.replay_fraction, replay_capacity=lc.replay_capacity,
            contrastive_coef=lc.contrastive_coef, energy_reg_coef=lc.energy_reg_coef,
            compile_gradient=bool(config.compile)).to(device)
        if config.compile and self.energy.has_input_grads and data is not None:
            print("compile=true: the energy gradient is compiled during the first steps (about 20 s on 2 CPU cores "
                  "with an empty inductor cache); agent.compile=false runs it eagerly")

    @classmethod
    def from_saved(cls, config: DictConfig, task: str, extras: dict, device: str | torch.device = "cpu") -> EBMAgent:
        hilp = HILPAgent(OmegaConf.create(extras["hilp_config"]), task)
        return cls(config, task, hilp=hilp, device=device)

    @classmethod
    def for_benchmark(cls, config: DictConfig, task, size: DictConfig) -> EBMAgent:
        """On an untrained HILP agent of the size's networks."""
        hilp = HILPAgent(HILPAgent.make_config({"model": {"hidden": list(size.hidden)}}), task)
        return cls(config, task, hilp=hilp)

    def _k_step_radius(self, train_rb) -> float:
        """The ``relabel.radius_quantile`` quantile of the k-step (latent -> target) pairs' latent lengths."""
        device = module_device(self.hilp.encoder)
        with torch.no_grad():  # a high quantile: stitch data hover at their goal half the time
            pairs = torch.cat([self._encode(train_rb.sample().to(device)) for _ in range(8)])
            lengths = (pairs["target_latent"] - pairs["latent"]).norm(dim=-1)
        return float(lengths.quantile(float(self.config.relabel.radius_quantile)))

    def _make_relabel(self, data: OfflineData) -> tuple[ValueGuidedRelabel | None, float]:
        rc, encoder = self.config.relabel, self.hilp.encoder
        if not rc.p_random:
            with torch.random.fork_rng():
                return None, self._k_step_radius(data.train_buffer)
        ds = data.dataset
        with torch.no_grad():
            idx = torch.randint(len(ds), (int(rc.candidates),))
            candidates = encoder.encode(ds[idx]["observation"].to(module_device(encoder)))
        radius = rc.radius if rc.radius is not None else self._k_step_radius(data.train_buffer)
        relabel = ValueGuidedRelabel(candidates, p_random=float(rc.p_random), radius=float(radius),
                                     num_knns=int(rc.knns), max_recursions=int(rc.max_recursions))
        return relabel, relabel.radius

    @property
    def alpha(self) -> float:
        return float(self.loss_module.alpha.detach())

    # --- training ------------------------------------------------------------------------
    def prepare(self, batch: TensorDictBase) -> TensorDictBase:
        """Float32 latents of observation, k-step target and goal (as the planner sees them), then the
        value-guided relabelling of a fraction of the rows."""
        with torch.no_grad():
            batch = self._encode(batch)
            return self.relabel(batch) if self.relabel is not None else batch

    def loss(self, batch: TensorDictBase) -> TensorDictBase:
        return self.loss_module(batch)

    def make_optimizer(self, params=None) -> torch.optim.Optimizer:
        if params is not None:
            raise OGBenchInputError("the energy model's optimizer has two parameter groups (network, log-alpha); "
                                    "it cannot be built over other parameters")
        oc = self.config.optim
        return torch.optim.Adam([{"params": list(self.energy.parameters()), "lr": oc.lr},
                                 {"params": [self.loss_module.log_alpha], "lr": oc.alpha_lr}], fused=bool(oc.fused))

    # --- evaluation ----------------------------------------------------------------------
    def planner_settings(self) -> dict:
        pc = self.config.planner
        return {"steps": int(pc.steps), "step_size": float(pc.step_size) if pc.step_size is not None else self.alpha,
                "goal_radius": resolve_goal_radius(pc.goal_radius, self.target_radius)}

    def available_methods(self) -> list[str]:
        return [self.name, "hilp"]

    def policies(self, data, names=None):
        names = names or ([self.name, "hilp"] if self.config.eval.compare_hilp else [self.name])
        encoder, actor = self.hilp.encoder, self.hilp.actor
        for name in names:
            if name == self.name:
                yield name, RefinementActor(EnergyPlanner(encoder, self.energy, **self.planner_settings()), actor)
            else:
                yield name, make_hilp_policy(encoder, actor)

    def evaluation_extras(self, data: OfflineData, *, seed: int = 0) -> dict:
        """The planner settings and the basin statistics on validation states (the data's own goals)."""
        ec, val_rb = self.config.eval, data.val_buffer
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            n = int(ec.basin_states)
            with torch.no_grad():
                device = module_device(self.energy)
                parts = [self._encode(val_rb.sample().to(device)) for _ in range(-(-n // val_rb.batch_size))]
            batch = torch.cat(parts)[:n]
            basin = [basin_statistics(self.energy, batch["latent"], batch["goal_latent"],
                                      init_noise=ec.basin_init_noise, steps=int(s), step_size=self.alpha)
                     for s in ec.basin_steps]
        return {"planner": self.planner_settings(), "basin": basin}

    def figures(self, observations, start, goal, layout, settings) -> dict:
        from torchrl_ebm.viz import plot_energy_landscape, plot_latent_plan

        encoder = self.hilp.encoder
        planner = EnergyPlanner(encoder, self.energy, steps=int(self.config.planner.steps), step_size=self.alpha)
        prefix = "" if self.name == "ebm" else f"{self.name}_"  # variants share a pipeline folder with ebm
        return {
            f"{prefix}energy_landscape": plot_energy_landscape(
                self.energy, encoder, observations, start, goal, layout,
                title=f"{self.task.name}, task {settings.task_id}: energy relative to the current state"),
            f"{prefix}latent_plan": plot_latent_plan(planner, observations, start, goal, layout,
                                            n=int(settings.plan_waypoints), beta=float(settings.plan_beta)),
        }

    # --- saving --------------------------------------------------------------------------
    def extra_results(self) -> dict:
        return {"target_offset": int(self.config.target_offset), "alpha": self.alpha,
                "relabel": None if self.relabel is None else {"p_random": self.relabel.p_random,
                                                               "radius": self.relabel.radius},
                "hilp_checkpoint": str(self.config.hilp_checkpoint)}

    def saved_extras(self) -> dict:
        return {"target_radius": self.target_radius, "hilp_config": OmegaConf.to_container(self.hilp.config),
                "hilp_checkpoint": str(self.config.hilp_checkpoint), "hilp_sha256": self.hilp_digest}

    def load_extras(self, extras: dict) -> None:
        self.target_radius = extras.get("target_radius")
        self.hilp_digest = extras.get("hilp_sha256")


def _hilp_path(config: DictConfig) -> str:
    if not config.hilp_checkpoint:
        raise OGBenchInputError(f"agent {config.name} needs agent.hilp_checkpoint=<hilp_model.pt> (train it with agent=hilp)")
    return str(config.hilp_checkpoint)
