"""EBM recipe building blocks: the energy model on a frozen HILP encoder, its IO, and training."""
from __future__ import annotations

import json
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict.nn import TensorDictModule, TensorDictSequential

from common import autocast, check_resume, log_metrics, make_logger, MetricMeans, resolve_device, resume_signature, \
    seed_everything, \
    training_loop
from hilp import load_hilp_model
from torchrl_ebm.devices import module_device
from torchrl_ebm.checkpoint import atomic_write_text, load_checkpoint, rng_state, save_checkpoint, set_rng_state
from torchrl_ebm.data import GoalConditionedReplayBuffer, GoalSampling, OGBenchExperienceReplay, ValueGuidedRelabel
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.evaluation import basin_statistics, evaluate_goal_policy
from torchrl_ebm.modules import TransitionEnergy
from torchrl_ebm.objectives import EnergyShapingLoss
from torchrl_ebm.planning import EnergyPlanner, make_hilp_policy, RefinementActor

MODEL_FILE = "ebm_model.pt"


def resolve_task(cfg: DictConfig) -> str:
    if cfg.task:
        return cfg.task
    return load_checkpoint(cfg.hilp_checkpoint)["task"]


def make_ebm_buffers(cfg: DictConfig, task: str):
    kw = dict(data_dir=cfg.data.data_dir, root=cfg.data.cache_dir, generate_if_missing=cfg.data.generate_if_missing)
    goals = GoalSampling(**OmegaConf.to_container(cfg.data.goals))
    out = []
    for split in ("train", "val"):
        ds = OGBenchExperienceReplay(task, split=split, **kw)
        out.append(GoalConditionedReplayBuffer(storage=ds._storage, batch_size=cfg.train.batch_size,
                                               value_goals=goals, actor_goals=None,
                                               target_offset=cfg.data.target_offset,
                                               cap_target_at_goal=cfg.data.cap_target_at_goal))
    return out


class _EncodeTogether(torch.nn.Module):
    """Member 0's latents of several equally shaped observation tensors, in one encoder call."""

    def __init__(self, encoder):
        super().__init__()
        self.encoder = encoder

    def forward(self, *observations: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return self.encoder.encode(torch.cat(observations)).split(observations[0].shape[0])


def latent_encoder(encoder) -> TensorDictModule:
    """observation / target_observation / goal -> latent / target_latent / goal_latent (member 0, one call)."""
    return TensorDictModule(_EncodeTogether(encoder), in_keys=["observation", "target_observation", "goal"],
                            out_keys=["latent", "target_latent", "goal_latent"])


def k_step_radius(cfg: DictConfig, encoder, encode, train_rb) -> float:
    """The ``data.relabel.radius_quantile`` quantile of the k-step (latent -> target) pairs' latent lengths."""
    with torch.no_grad():  # a high quantile: stitch data hover at their goal half the time
        pairs = torch.cat([encode(train_rb.sample().to(module_device(encoder))) for _ in range(8)])
        lengths = (pairs["target_latent"] - pairs["latent"]).norm(dim=-1)
    return float(lengths.quantile(float(cfg.data.relabel.radius_quantile)))


def make_relabel(cfg: DictConfig, task: str, encoder, encode, train_rb) -> ValueGuidedRelabel | None:
    """``data.relabel``: value-guided random-goal targets (None when ``p_random`` is 0)."""
    rc = cfg.data.relabel
    if not rc.p_random:
        return None
    ds = OGBenchExperienceReplay(task, split="train", data_dir=cfg.data.data_dir, root=cfg.data.cache_dir)
    with torch.no_grad():
        idx = torch.randint(len(ds), (int(rc.candidates),))
        candidates = encoder.encode(ds[idx]["observation"].to(module_device(encoder)))
    radius = rc.radius if rc.radius is not None else k_step_radius(cfg, encoder, encode, train_rb)
    return ValueGuidedRelabel(candidates, p_random=float(rc.p_random), radius=float(radius), num_knns=int(rc.knns),
                              max_recursions=int(rc.max_recursions))


def save_ebm_model(path: Path, energy, loss: EnergyShapingLoss, cfg: DictConfig, task: str, step: int,
                   target_radius: float | None = None) -> None:
    save_checkpoint(path, {
        "task": task, "step": step, "hilp_checkpoint": str(Path(cfg.hilp_checkpoint).resolve()),
        "latent_dim": energy.latent_dim, "energy_hidden": list(cfg.model.energy_hidden),
        "energy": energy.state_dict(), "alpha": float(loss.alpha.detach()),
        "target_offset": int(cfg.data.target_offset), "target_radius": target_radius,
    })


def load_ebm_model(path: str | Path) -> dict:
    """``{"energy", "alpha", "task", "step", "hilp_checkpoint", "target_offset", "target_radius"}``.

    ``target_radius``: the latent length of the k-step targets (None in files written before it was saved).
    """
    blob = load_checkpoint(path)
    energy = TransitionEnergy(blob["latent_dim"], num_cells=tuple(blob["energy_hidden"]))
    energy.load_state_dict(blob["energy"])
    energy.eval()
    return {**{k: blob[k] for k in ("alpha", "task", "step", "hilp_checkpoint", "target_offset")}, "energy": energy,
            "target_radius": blob.get("target_radius")}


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


def make_ebm_policy(hilp: dict, energy, *, steps: int, step_size: float, goal_radius: float | None = None
                    ) -> RefinementActor:
    planner = EnergyPlanner(hilp["encoder"], energy, steps=steps, step_size=step_size, goal_radius=goal_radius)
    return RefinementActor(planner, hilp["actor"])


def evaluate_ebm(hilp: dict, energy, alpha: float, cfg: DictConfig, task: str, *, progress: bool = True,
                 target_radius: float | None = None) -> dict:
    step_size = float(cfg.planner.step_size) if cfg.planner.step_size is not None else alpha
    goal_radius = resolve_goal_radius(cfg.planner.goal_radius, target_radius)
    kw = dict(episodes_per_task=cfg.eval.episodes_per_task, seed=cfg.seed, max_episode_steps=cfg.eval.max_episode_steps,
              progress=progress)
    with torch.random.fork_rng():
        policy = make_ebm_policy(hilp, energy, steps=cfg.planner.steps, step_size=step_size, goal_radius=goal_radius)
        out = {"ebm": evaluate_goal_policy(policy, task, **kw),
               "planner": {"steps": int(cfg.planner.steps), "step_size": step_size, "goal_radius": goal_radius}}
        if cfg.eval.compare_hilp:
            out["hilp"] = evaluate_goal_policy(make_hilp_policy(hilp["encoder"], hilp["actor"]), task, **kw)
    return out


def basin_report(energy, encode, val_rb, alpha: float, cfg: DictConfig) -> list[dict]:
    """Basin statistics on validation states, for each of ``eval.basin_steps`` refinement steps."""
    with torch.random.fork_rng():
        torch.manual_seed(cfg.seed)
        n = int(cfg.eval.basin_states)
        with torch.no_grad():
            device = module_device(energy)
            parts = [encode(val_rb.sample().to(device)) for _ in range(-(-n // cfg.train.batch_size))]
        batch = torch.cat(parts)[:n]
        return [basin_statistics(energy, batch["latent"], batch["goal_latent"], init_noise=cfg.eval.basin_init_noise,
                                 steps=int(s), step_size=alpha) for s in cfg.eval.basin_steps]


def train_ebm(cfg: DictConfig, run_dir: str | Path, *, progress: bool = True) -> dict:
    """Train the energy model on the frozen HILP encoder; resumable. Writes ``ebm_model.pt`` and ``results.json``."""
    run_dir = Path(run_dir)
    if not Path(cfg.hilp_checkpoint).is_file():
        raise OGBenchInputError(f"{cfg.hilp_checkpoint}: HILP checkpoint not found (train it with train_hilp.py)")
    device = resolve_device(cfg.device)
    mixed_precision = autocast(str(cfg.train.precision), device)  # bad values refused before anything is written
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    task = resolve_task(cfg)
    seed_everything(cfg.seed)
    hilp = load_hilp_model(cfg.hilp_checkpoint)
    hilp["encoder"], hilp["actor"] = hilp["encoder"].to(device), hilp["actor"].to(device)
    encoder = hilp["encoder"].requires_grad_(False)  # frozen: never trained here
    encode = latent_encoder(encoder)
    train_rb, val_rb = make_ebm_buffers(cfg, task)

    relabel = make_relabel(cfg, task, encoder, encode, train_rb)
    if relabel is not None:
        target_radius = relabel.radius
    else:
        with torch.random.fork_rng():
            target_radius = k_step_radius(cfg, encoder, encode, train_rb)
    plain_encode = encode  # the data's own goals and targets (basin statistics)
    if relabel is not None:  # training and validation batches
        encode = TensorDictSequential(encode, relabel)
        print(f"value-guided relabelling: p_random={relabel.p_random}, radius={relabel.radius:.2f}")

    energy = TransitionEnergy(encoder.latent_dim, num_cells=tuple(cfg.model.energy_hidden)).to(device)
    lc = cfg.loss
    loss = EnergyShapingLoss(energy, alpha_init=lc.alpha_init, step_size_spread=lc.step_size_spread,
                             min_steps=lc.min_steps, max_steps=lc.max_steps, langevin_noise=lc.langevin_noise,
                             init_noise=lc.init_noise, loss_on=lc.loss_on, composed_in_training=lc.composed_in_training,
                             detach_between_steps=lc.detach_between_steps, replay_fraction=lc.replay_fraction,
                             replay_capacity=lc.replay_capacity, contrastive_coef=lc.contrastive_coef,
                             energy_reg_coef=lc.energy_reg_coef, compile_gradient=bool(cfg.train.compile)).to(device)
    optimizer = torch.optim.Adam([
        {"params": list(energy.parameters()), "lr": cfg.optim.lr},
        {"params": [loss.log_alpha], "lr": cfg.optim.alpha_lr},
    ], fused=bool(cfg.optim.fused))

    ckpt_path = run_dir / "checkpoints" / "last.pt"
    signature = resume_signature(cfg, keys=("hilp_checkpoint", "task", "seed", "data", "model", "loss", "optim"))
    step = 0
    if cfg.train.resume and ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path)
        if ckpt["signature"] != signature:
            check_resume(ckpt["signature"], cfg, ckpt_path)  # raises with the standard message
        loss.load_state_dict(ckpt["loss"])
        optimizer.load_state_dict(ckpt["optimizer"])
        if ckpt.get("replay") is not None and loss.replay_buffer is not None:
            loss.replay_buffer.load_state_dict(ckpt["replay"])
        step = ckpt["step"]
        set_rng_state(ckpt["rng"])
        print(f"resumed from {ckpt_path} at step {step}")

    def checkpoint(at_step: int):
        save_checkpoint(ckpt_path, {
            "step": at_step, "signature": signature, "rng": rng_state(), "loss": loss.state_dict(),
            "optimizer": optimizer.state_dict(),
            "replay": loss.replay_buffer.state_dict() if loss.replay_buffer is not None else None,
        })

    def update(batch):
        with torch.no_grad():
            batch = encode(batch)  # float32 latents, as the planner sees them
        with mixed_precision():
            out = loss(batch)
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        optimizer.zero_grad(set_to_none=True)
        total.backward()
        optimizer.step()
        return out.detach()

    def validate():
        with torch.random.fork_rng():
            val = MetricMeans()
            replay, loss.replay_buffer = loss.replay_buffer, None  # validation neither reads nor feeds it
            try:
                for _ in range(cfg.train.val_batches):
                    with torch.no_grad():
                        batch = encode(val_rb.sample().to(device))
                    with mixed_precision():
                        val.add(loss(batch))
            finally:
                loss.replay_buffer = replay
        return val.pop()

    logger = make_logger(cfg, run_dir)
    if cfg.train.compile and energy.has_input_grads:
        print("train.compile=true: the energy gradient is compiled during the first steps (about 20 s on 2 CPU "
              "cores with an empty inductor cache); train.compile=false runs it eagerly")
    start_time = time.perf_counter()
    step, stopped = training_loop(
        step=step, total_steps=int(cfg.train.steps), sample=lambda: train_rb.sample().to(device, non_blocking=True),
        update=update, checkpoint=checkpoint,
        train_cfg=cfg.train, logger=logger, validate=validate,
        postfix=lambda m: {"dist": f"{m['ebm/final_distance_fresh']:.3f}", "cos": f"{m['ebm/direction_cosine']:.2f}"},
        desc=f"ebm {task}", progress=progress,
    )
    if stopped:
        return {"stopped_at": step}

    save_ebm_model(run_dir / MODEL_FILE, energy, loss, cfg, task, step, target_radius=target_radius)
    final = evaluate_ebm(hilp, energy, float(loss.alpha.detach()), cfg, task, progress=progress,
                         target_radius=target_radius)
    final["basin"] = basin_report(energy, plain_encode, val_rb, float(loss.alpha.detach()), cfg)
    for method in ("ebm", "hilp"):
        if method in final:
            log_metrics(logger, {f"eval/{method}/overall_success": final[method]["overall"]}, step)
    results = {
        "task": task, "method": "ebm", "seed": cfg.seed, "size": cfg.size.name, "steps": step,
        "target_offset": int(cfg.data.target_offset), "alpha": float(loss.alpha.detach()),
        "relabel": None if relabel is None else {"p_random": relabel.p_random, "radius": relabel.radius},
        "train_seconds_this_run": time.perf_counter() - start_time, "checkpoint": str(run_dir / MODEL_FILE),
        "hilp_checkpoint": str(cfg.hilp_checkpoint), "final": final,
        "config": OmegaConf.to_container(cfg, resolve=True),
    }
    atomic_write_text(run_dir / "results.json", json.dumps(results, indent=2))
    return results
