"""The ant expert of OGBench's antmaze datasets, trained here with torchrl's SAC (``recipes/train_ant_expert.py``).

OGBench collects its antmaze datasets with a noisy SAC ant that follows a commanded xy direction
(``data_gen_scripts/main_sac.py`` on ``online-ant-xy-v0``: ``online-ant-v0`` wrapped in
``GymXYWrapper``, 27-D ant state without xy + a unit direction z, reward ``(xy' - xy) . z``, z redrawn
every 100 steps). No expert can be downloaded here, so we train one with torchrl's
:class:`~torchrl.objectives.SACLoss`, a :class:`~torchrl.collectors.Collector`, a replay buffer and a
Polyak target, with OGBench's settings (``impls/agents/sac.py``): 256-256 GELU MLPs without LayerNorm, a
tanh-squashed Gaussian actor with state-dependent std (log-std in [-5, 2], heads initialised as
``default_init(0.01)``), the min of 2 critics, automatic temperature with target entropy -4, one
Adam (lr 1e-4) over everything, batch 256, gamma 0.99, tau 0.005 stepped from the pre-update
parameters, 10k random steps, one update per env step, 400k env steps.

Where we differ: torchrl's SAC losses are OGBench's up to constant factors (its critic loss sums the
two members, OGBench averages them; its temperature loss is ``-log_alpha (log_prob + H)`` where OGBench
has ``alpha (-log_prob - H)``: the same sign of step, a different scale), harmless under Adam; updates
come in blocks (``frames_per_batch`` env steps, then as many updates) instead of interleaved.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict  # noqa: F401 (the docstring examples use it)
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.checkpoint import Checkpoint, GlobalRNGState, StateDictCheckpointAdapter
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import DoubleToFloat, GymWrapper, StepCounter, TransformedEnv
from torchrl.envs.libs.gym import set_gym_backend
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate
from tqdm.auto import tqdm

from torchrl_ebm.checkpoint import atomic_write_text, save_checkpoint
from torchrl_ebm.data.generation.policies import DirectionPolicy
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.modules.mlp import make_mlp, variance_scaling_uniform_

__all__ = ["make_online_ant_env", "make_sac_actor", "make_sac_qvalue", "train_ant_expert", "direction_displacement",
           "load_ant_expert", "save_ant_expert", "AntDirectionPolicy", "DEFAULT_ANT_EXPERT", "resolve_expert"]

DEFAULT_ANT_EXPERT = Path(__file__).with_name("ant_expert.pt")
"""The expert we trained with :func:`train_ant_expert` (400k env steps), shipped with the package; its
record (quality, training time, config) is ``ant_expert.json`` beside it."""
OBS_DIM, ACT_DIM = 29, 8  # 27-D ant state (no xy) + the 2-D direction; 8 joint torques
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


def make_online_ant_env(*, seed: int | None = None, resample_interval: int = 100, device="cpu") -> TransformedEnv:
    """OGBench's ``online-ant-xy-v0`` as a torchrl env: ``observation`` [29] (float32), reward = the
    displacement along the commanded direction, 1000-step episodes, terminated when unhealthy."""
    import gymnasium

    import ogbench.online_locomotion  # noqa: F401  (registers online-ant-v0)
    from ogbench.online_locomotion.wrappers import GymXYWrapper

    gym_env = GymXYWrapper(gymnasium.make("online-ant-v0"), resample_interval=int(resample_interval))
    with set_gym_backend("gymnasium"):
        base = GymWrapper(gym_env, device=device)
    env = TransformedEnv(base, DoubleToFloat())
    env.append_transform(StepCounter())
    if seed is not None:
        env.set_seed(int(seed))
    return env


class _ClampedScale(nn.Module):
    """``(loc, log_std) -> (loc, exp(clip(log_std, -5, 2)))`` (OGBench's ``GCActor`` clipping)."""

    def forward(self, loc: torch.Tensor, log_std: torch.Tensor):
        return loc, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()


def make_sac_actor(observation_dim: int = OBS_DIM, action_dim: int = ACT_DIM, *, num_cells=(256, 256),
                   fc_scale: float = 0.01) -> ProbabilisticActor:
    """OGBench SAC's actor: GELU MLP trunk (last hidden layer activated, no LayerNorm), mean and log-std
    heads initialised as ``default_init(fc_scale)``, tanh-squashed Gaussian (torchrl ``TanhNormal``).

    Examples:
        >>> actor = make_sac_actor(num_cells=(16,))
        >>> actor(TensorDict(observation=torch.zeros(3, 29), batch_size=[3]))["action"].shape
        torch.Size([3, 8])
    """
    trunk = make_mlp(observation_dim, num_cells[-1], tuple(num_cells[:-1]), layer_norm=False, activate_last_layer=True)
    head = nn.Linear(num_cells[-1], 2 * action_dim)  # [mean, log_std], each initialised as default_init(fc_scale)
    variance_scaling_uniform_(head.weight, fc_scale)
    nn.init.zeros_(head.bias)
    module = TensorDictSequential(
        TensorDictModule(nn.Sequential(trunk, head), in_keys=["observation"], out_keys=["params"]),
        TensorDictModule(lambda p: p.chunk(2, -1), in_keys=["params"], out_keys=["loc", "log_std"]),
        TensorDictModule(_ClampedScale(), in_keys=["loc", "log_std"], out_keys=["loc", "scale"]),
    )
    return ProbabilisticActor(module, in_keys=["loc", "scale"], out_keys=["action"], distribution_class=TanhNormal,
                              distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=False,
                              default_interaction_type=ExplorationType.RANDOM)


def make_sac_qvalue(observation_dim: int = OBS_DIM, action_dim: int = ACT_DIM, *, num_cells=(256, 256)) -> ValueOperator:
    """OGBench SAC's critic member: a GELU MLP on ``[observation, action]`` (no LayerNorm); ``SACLoss``
    makes the ensemble of 2."""
    return ValueOperator(make_mlp(observation_dim + action_dim, 1, tuple(num_cells), layer_norm=False),
                         in_keys=["observation", "action"])


@torch.no_grad()
def direction_displacement(policy, *, episodes: int = 10, steps: int = 200, seed: int = 10_000) -> dict:
    """The expert's quality: mean displacement per step along the commanded direction (the env's
    reward), over ``episodes`` episodes of ``steps`` steps with one held-out direction each (the env
    seeded from ``seed``, which the training never uses; the direction is not resampled within an
    episode). ``policy=None`` measures uniformly random actions."""
    rewards, falls = [], 0
    for k in range(episodes):
        env = make_online_ant_env(seed=seed + k, resample_interval=steps + 1)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            if policy is None:
                td = env.rollout(steps, break_when_any_done=True)
            else:
                td = env.rollout(steps, policy, break_when_any_done=True)
        rewards.append(float(td["next", "reward"].sum()) / steps)  # a fall ends the episode: no displacement after it
        falls += int(bool(td["next", "terminated"].any()))
        env.close()
    return {"displacement_per_step": float(np.mean(rewards)), "std": float(np.std(rewards)), "episodes": episodes,
            "steps": steps, "falls": falls}


def train_ant_expert(cfg: DictConfig, run_dir: str | Path, *, progress: bool = True) -> dict:
    """SAC on ``online-ant-xy-v0`` with ``cfg`` (``recipes/config/ant_expert.yaml``); resumes from
    ``<run>/checkpoints/last`` (loss module, optimizer, RNG, step, the replay buffer); writes
    ``<run>/ant_expert.pt`` (the actor) and ``<run>/results.json`` (quality beside a random policy)."""
    run_dir = Path(run_dir)
    steps, batch, fpb = int(cfg.env_steps), int(cfg.batch_size), int(cfg.frames_per_batch)
    if int(cfg.buffer_size) < int(cfg.random_steps):
        raise OGBenchInputError(f"buffer_size={cfg.buffer_size} < random_steps={cfg.random_steps}: the updates "
                                f"would never start")
    if steps < 1 or batch < 1 or fpb < 1 or int(cfg.random_steps) < 0:
        raise OGBenchInputError(f"env_steps, batch_size, frames_per_batch must be >= 1 and random_steps >= 0 "
                                f"(got {steps}, {batch}, {fpb}, {cfg.random_steps})")
    torch.manual_seed(int(cfg.seed))
    actor = make_sac_actor(num_cells=tuple(cfg.hidden))
    loss = SACLoss(actor, make_sac_qvalue(num_cells=tuple(cfg.hidden)), num_qvalue_nets=2, loss_function="l2",
                   alpha_init=1.0, fixed_alpha=False, target_entropy=float(cfg.target_entropy))
    loss.make_value_estimator(gamma=float(cfg.discount))
    updater = SoftUpdate(loss, tau=float(cfg.tau))
    optimizer = torch.optim.Adam(loss.parameters(), lr=float(cfg.lr))
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(int(cfg.buffer_size)), batch_size=batch)
    state = {"step": 0, "updates": 0, "seconds": 0.0}  # seconds: training wall time over every invocation

    class _Run:
        def state_dict(self):
            return dict(state)

        def load_state_dict(self, s):
            state.update(s)

    checkpoint = Checkpoint()
    for name, component in {"loss": loss, "optimizer": optimizer, "buffer": buffer, "rng": GlobalRNGState(),
                            "run": _Run()}.items():
        checkpoint.register(name, component, adapter=StateDictCheckpointAdapter("torch"))
    path = run_dir / "checkpoints" / "last"
    if path.exists():
        checkpoint.load(path)
    start_step, seconds_before = state["step"], float(state.get("seconds", 0.0))
    if start_step >= steps:  # finished: evaluate and write the outputs again, train no further
        return _finish(cfg, run_dir, actor, state, 0.0, {})
    collector = Collector(lambda: make_online_ant_env(seed=int(cfg.seed) + start_step), actor, frames_per_batch=fpb,
                          total_frames=max(fpb, steps - start_step), init_random_frames=max(0, int(cfg.random_steps) - start_step),
                          auto_register_policy_transforms=False)
    bar = tqdm(total=steps, initial=start_step, desc="SAC ant expert", disable=not progress)
    started, metrics = time.perf_counter(), {}
    try:
        for data in collector:
            buffer.extend(data.reshape(-1))
            state["step"] += data.numel()
            bar.update(data.numel())
            # one update per env step once the buffer holds random_steps transitions (OGBench: steps - seed_steps + 1)
            n_updates = min(data.numel(), len(buffer) - int(cfg.random_steps) + 1)
            if n_updates > 0:
                for _ in range(n_updates):
                    out = loss(buffer.sample())
                    total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
                    optimizer.zero_grad(set_to_none=True)
                    total.backward()
                    updater.step()  # towards the pre-update parameters, as OGBench's target_update
                    optimizer.step()
                    state["updates"] += 1
                metrics = {k: float(out[k].detach()) for k in ("loss_qvalue", "loss_actor", "alpha", "entropy")}
                bar.set_postfix(q=f"{metrics['loss_qvalue']:.3f}", alpha=f"{metrics['alpha']:.3f}")
            if state["step"] // int(cfg.checkpoint_interval) > (state["step"] - data.numel()) // int(cfg.checkpoint_interval):
                state["seconds"] = seconds_before + time.perf_counter() - started
                checkpoint.save(path)
            if state["step"] >= steps:
                break
    finally:
        bar.close()
        collector.shutdown()
    state["seconds"] = seconds_before + time.perf_counter() - started
    checkpoint.save(path)
    return _finish(cfg, run_dir, actor, state, time.perf_counter() - started, metrics)


def save_ant_expert(actor: ProbabilisticActor, path: str | Path, *, hidden, env_steps: int) -> Path:
    """Writes ``actor`` (of :func:`make_sac_actor` with ``hidden``) where :func:`load_ant_expert` reads it."""
    path = Path(path)
    save_checkpoint(path, {"format": "torchrl_ebm.ant_expert/1", "hidden": list(hidden), "env_steps": int(env_steps),
                           "actor": actor.state_dict()})
    return path


def _finish(cfg: DictConfig, run_dir: Path, actor, state: dict, seconds: float, metrics: dict) -> dict:
    model = save_ant_expert(actor, run_dir / "ant_expert.pt", hidden=cfg.hidden, env_steps=state["step"])
    quality = direction_displacement(actor.eval(), episodes=int(cfg.eval_episodes), steps=int(cfg.eval_steps))
    random = direction_displacement(None, episodes=int(cfg.eval_episodes), steps=int(cfg.eval_steps))
    results = {"env_steps": state["step"], "updates": state["updates"], "seconds_this_invocation": seconds,
               "train_seconds_total": float(state.get("seconds", 0.0)),
               "expert": quality, "random": random, "last_metrics": metrics, "model": str(model),
               "config": OmegaConf.to_container(cfg, resolve=True)}
    atomic_write_text(run_dir / "results.json", json.dumps(results, indent=2))
    return results


def load_ant_expert(path: str | Path) -> ProbabilisticActor:
    """The actor saved by :func:`train_ant_expert`, in eval mode."""
    blob = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(blob, dict) or blob.get("format") != "torchrl_ebm.ant_expert/1":
        raise OGBenchInputError(f"{path}: not an ant expert written by train_ant_expert")
    actor = make_sac_actor(num_cells=tuple(blob["hidden"]))
    actor.load_state_dict(blob["actor"])
    return actor.eval()


def _deterministic_action(actor: ProbabilisticActor, observation: torch.Tensor) -> torch.Tensor:
    """The deterministic action of a :func:`make_sac_actor` actor, ``[*B, 29] -> [*B, 8]``, computed from its
    mean network directly: ``tanh(loc)`` clamped to ``+-(1 - resolution)``, which is what torchrl's
    ``TanhNormal(low=-1, high=1).deterministic_sample`` gives (its safe tanh transform of the Gaussian's mean;
    equal to the actor's own ``DETERMINISTIC`` output, tested). Why not the actor's own call: it writes five
    tensordict entries through ``TensorDictModule`` and builds the distribution, 1.2 ms per batch-1 call on
    our 2-core machines against 0.13 ms for the network, and the generator calls it at every step of every
    antmaze episode (3.4x the simulator's step)."""
    params = actor.module[0][0].module(observation)  # the trunk and the [mean, log_std] head of make_sac_actor
    loc = params.chunk(2, -1)[0]
    lim = 1.0 - torch.finfo(loc.dtype).resolution
    return loc.tanh().clamp(-lim, lim)


class AntDirectionPolicy(DirectionPolicy):
    """The generator's ant policy: the expert's deterministic action (``tanh`` of its mean,
    :func:`_deterministic_action`) on ``[ant state without xy (27), direction (2)]``, as OGBench queries
    it (temperature 0)."""

    def __init__(self, path: str | Path):
        self.path = str(path)
        self._actor = None

    def __getstate__(self):  # picklable for worker processes: the file is reloaded there
        return {"path": self.path, "_actor": None}

    def __call__(self, observation: np.ndarray, direction: np.ndarray) -> np.ndarray:
        if self._actor is None:
            self._actor = load_ant_expert(self.path)
        ob = np.concatenate([np.asarray(observation, dtype=np.float32)[2:], np.asarray(direction, dtype=np.float32)])
        with torch.no_grad():
            action = _deterministic_action(self._actor, torch.from_numpy(ob)[None])
        return action[0].numpy().astype(np.float64)


def resolve_expert(task, expert=None) -> DirectionPolicy | None:
    """The generator's expert for ``task``: ``expert`` itself (a :class:`DirectionPolicy`), an
    :class:`AntDirectionPolicy` on a path, or for OGBench's antmaze the shipped :data:`DEFAULT_ANT_EXPERT`
    when it exists; ``None`` otherwise (the point needs none)."""
    if isinstance(expert, DirectionPolicy):
        return expert
    if expert is not None:
        path = Path(expert).expanduser()
        if not path.is_file():
            raise OGBenchInputError(f"expert={expert}: no such file (an ant_expert.pt of recipes/train_ant_expert.py)")
        load_ant_expert(path)  # a clear error now, not in a worker
        return AntDirectionPolicy(path)
    if task.agent == "ant" and task.source == "ogbench" and DEFAULT_ANT_EXPERT.is_file():
        return AntDirectionPolicy(DEFAULT_ANT_EXPERT)
    return None
