"""Speed benchmark of every shipped loss, the planner and evaluation (see config/benchmark.yaml)."""
from __future__ import annotations

import json
import platform
import statistics
import time
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils.flop_counter import flop_registry

from common import autocast
from hilp import make_hilp_modules
from hilp_seeds import hilp_losses
from torchrl_ebm.checkpoint import atomic_write_text
from torchrl_ebm.evaluation import evaluate_goal_policy
from torchrl_ebm.modules import HilbertEncoder, make_mlp, make_skill_actor, StackedEnsemble, TransitionEnergy
from torchrl_ebm.objectives import EnergyShapingLoss, ForeachSoftUpdate, HilbertRepresentationLoss, \
    sample_unit_skills, SeedStack, SkillPolicyLoss
from torchrl_ebm.planning import EnergyPlanner, RefinementActor

CONFIG_DIR = Path(__file__).resolve().parent / "config"


class FlopCounter(TorchDispatchMode):
    """Counts matmul/conv FLOPs with torch's own formulas (``torch.utils.flop_counter``), without the
    module tracker of ``FlopCounterMode`` (which cannot walk TensorDict parameter containers)."""

    def __init__(self):
        super().__init__()
        self.total = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        out = func(*args, **kwargs)
        formula = flop_registry.get(func._overloadpacket)
        if formula is not None:
            self.total += formula(*args, **kwargs, out_val=out)
        return out


def matmul_peak_gflops(n: int = 512, repeats: int = 200, dtype: torch.dtype = torch.float32, rounds: int = 5) -> float:
    """The best rate of ``rounds`` rounds of ``repeats`` ``n x n`` matmuls (a peak: a neighbour's
    burst on a shared machine can only lower a round)."""
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    for _ in range(10):
        a @ b
    best = 0.0
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(repeats):
            a @ b
        best = max(best, 2 * n**3 * repeats / (time.perf_counter() - start) / 1e9)
    return best


def _hilp_batch(b: int, ob: int = 2, act: int = 2) -> TensorDict:
    return TensorDict({"observation": torch.randn(b, ob), "goal": torch.randn(b, ob), "action": torch.rand(b, act) * 2 - 1,
                       "next": {"observation": torch.randn(b, ob), "reward": -torch.ones(b, 1),
                                "terminated": torch.zeros(b, 1, dtype=torch.bool)}}, [b])


def _measure(step_fn, warmup: int, timed: int, rounds: int = 1) -> tuple[float, float]:
    """(steps per second, FLOPs per step): the median rate over ``rounds`` rounds of
    ``ceil(timed / rounds)`` steps (robust to a neighbour's burst on a shared machine)."""
    for _ in range(warmup):
        step_fn()
    with FlopCounter() as counter:
        step_fn()
    flops = counter.total
    per_round = max(1, -(-int(timed) // int(rounds)))
    rates = []
    for _ in range(int(rounds)):
        start = time.perf_counter()
        for _ in range(per_round):
            step_fn()
        rates.append(per_round / (time.perf_counter() - start))
    return statistics.median(rates), float(flops)


def bench_hilp(size: DictConfig, cfg: DictConfig, precision: str = "float32") -> dict:
    """The HILP update as train_hilp runs it (``train.precision=precision``)."""
    model_cfg = OmegaConf.create({"hidden": list(size.hidden), "latent_dim": 32, "encoder_ensemble": 2,
                                  "critic_ensemble": 2, "layer_norm": True})
    m = make_hilp_modules(model_cfg, 2, 2)
    hl, sl = HilbertRepresentationLoss(m["encoder"]), SkillPolicyLoss(m["actor"], m["critic"], m["value"], m["encoder"])
    ups = [ForeachSoftUpdate(hl, tau=0.005), ForeachSoftUpdate(sl, tau=0.005)]
    opt = torch.optim.Adam(list(hl.parameters()) + list(sl.parameters()), lr=3e-4, fused=True)
    batch = _hilp_batch(int(size.batch_size))
    mixed_precision = autocast(precision, torch.device("cpu"))

    def step():
        opt.zero_grad()
        with mixed_precision():
            out = hl(batch).update(sl(batch))
            total = sum(v for k, v in out.items() if k.startswith("loss_"))
        total.backward()
        for u in ups:
            u.step()
        opt.step()

    rate, flops = _measure(step, cfg.warmup_steps, cfg.timed_steps, cfg.timed_rounds)
    return {"steps_per_second": rate, "flops_per_step": flops}


def gciql_flops_per_step(size: DictConfig, ob: int = 2, act: int = 2) -> float:
    """FLOPs of one OGBench GCIQL update at this size, the reference HILP is compared with: the
    value's target ``V(s', g)`` and the target critic ``Q̄(s, g, a)`` forwards, then forward and
    backward of the critic ensemble (2), the value and the actor (the AWR actor loss reuses the
    critic's and value's forwards, as XLA does with identical computations). Counted with the
    same formulas on the same LN-MLPs (goal of the observation's size)."""
    hidden, b = tuple(size.hidden), int(size.batch_size)
    critic = StackedEnsemble(lambda: make_mlp(2 * ob + act, 1, hidden), 2)
    target = StackedEnsemble(lambda: make_mlp(2 * ob + act, 1, hidden), 2)
    value = make_mlp(2 * ob, 1, hidden)
    actor = make_mlp(2 * ob, 2 * act, hidden, layer_norm=False)
    s_g, s_g_a = torch.randn(b, 2 * ob), torch.randn(b, 2 * ob + act)
    with FlopCounter() as counter:
        with torch.no_grad():
            value(s_g)
            target(s_g_a)
        (critic(s_g_a).sum() + value(s_g).sum() + actor(s_g).sum()).backward()
    return float(counter.total)


def _hilp_box(size: DictConfig, seed: int) -> torch.nn.ModuleDict:
    torch.manual_seed(seed)
    model_cfg = OmegaConf.create({"hidden": list(size.hidden), "latent_dim": 32, "encoder_ensemble": 2,
                                  "critic_ensemble": 2, "layer_norm": True})
    m = make_hilp_modules(model_cfg, 2, 2)
    return torch.nn.ModuleDict(dict(hilbert=HilbertRepresentationLoss(m["encoder"]),
                                    skill=SkillPolicyLoss(m["actor"], m["critic"], m["value"], m["encoder"]),
                                    encoder=m["encoder"]))


def bench_seed_stack(size: DictConfig, cfg: DictConfig) -> dict:
    """S seeds of the HILP update: one :class:`SeedStack` (vmapped) step vs S separate steps."""
    n, b = int(cfg.seed_stack_seeds), int(size.batch_size)
    batch = TensorDict({k: torch.stack([v] * n) for k, v in _hilp_batch(b).items(True, True)}, [n, b])
    batch["skill"] = sample_unit_skills(n * b, 32).view(n, b, 32)
    stack = SeedStack([_hilp_box(size, s) for s in range(n)], hilp_losses)
    opt = torch.optim.Adam(stack.parameters(), lr=3e-4, fused=True)

    def stacked_step():
        opt.zero_grad()
        sum(v.sum() for v in stack(batch).values()).backward()
        stack.soft_update(0.005)
        opt.step()

    boxes = [_hilp_box(size, s) for s in range(n)]
    opts = [torch.optim.Adam(bx.parameters(), lr=3e-4, fused=True) for bx in boxes]
    ups = [[ForeachSoftUpdate(bx["hilbert"], tau=0.005), ForeachSoftUpdate(bx["skill"], tau=0.005)] for bx in boxes]

    def separate_steps():
        for s in range(n):
            opts[s].zero_grad()
            sum(hilp_losses(boxes[s], batch[s]).values()).backward()
            for u in ups[s]:
                u.step()
            opts[s].step()

    stacked, _ = _measure(stacked_step, cfg.warmup_steps, cfg.timed_steps, cfg.timed_rounds)
    separate, _ = _measure(separate_steps, cfg.warmup_steps, cfg.timed_steps, cfg.timed_rounds)
    return {"seeds": n, "stacked_seed_steps_per_second": n * stacked,
            "separate_seed_steps_per_second": n * separate, "gain": stacked / separate}


def bench_ebm(size: DictConfig, cfg: DictConfig, precision: str = "float32") -> dict:
    """The energy-shaping update as train_ebm runs it (3 refinement steps, ``train.precision=precision``,
    ``train.compile=cfg.ebm_compile``; the warm-up steps include the compilation)."""
    energy = TransitionEnergy(32, num_cells=tuple(size.energy_hidden))
    loss = EnergyShapingLoss(energy, min_steps=3, max_steps=3, compile_gradient=bool(cfg.ebm_compile))
    opt = torch.optim.Adam(loss.parameters(), lr=3e-4, fused=True)
    b = int(size.batch_size)
    batch = TensorDict(latent=torch.randn(b, 32), target_latent=torch.randn(b, 32), goal_latent=torch.randn(b, 32),
                       batch_size=[b])
    mixed_precision = autocast(precision, torch.device("cpu"))

    def step():
        opt.zero_grad()
        with mixed_precision():
            out = loss(batch)
        out["loss_refine"].backward()
        opt.step()

    rate, flops = _measure(step, cfg.warmup_steps, cfg.timed_steps, cfg.timed_rounds)
    return {"steps_per_second": rate, "flops_per_step": flops, "compiled": bool(cfg.ebm_compile)}


def bench_planner(size: DictConfig, cfg: DictConfig) -> dict:
    enc = HilbertEncoder(2, num_cells=tuple(size.hidden))
    planner = EnergyPlanner(enc, TransitionEnergy(32, num_cells=tuple(size.energy_hidden)), steps=cfg.planner_steps)
    out = {}
    with torch.no_grad():
        for b in cfg.planner_batches:
            td = TensorDict(observation=torch.randn(b, 2), goal=torch.randn(b, 2), batch_size=[b])
            for _ in range(5):
                planner(td)
            start = time.perf_counter()
            for _ in range(cfg.planner_repeats):
                planner(td)
            out[f"decision_ms_batch{b}"] = 1000 * (time.perf_counter() - start) / cfg.planner_repeats
    return out


def bench_eval(cfg: DictConfig) -> dict:
    """Env steps/s of the OGBench protocol: 5 x N episodes batched vs episodes run one at a time.

    Batched: :class:`~torchrl_ebm.envs.OGBenchVectorEnv` (default) and the ``SerialEnv`` of wrapped
    envs. One at a time: ``eval_single_episodes`` episodes (tasks 1..5 in turn) with the wrapped
    TorchRL env, as a user would loop over episodes; the rate is per env step, so the episode
    count does not matter.
    """
    enc = HilbertEncoder(2, num_cells=(256, 256, 256))
    planner = EnergyPlanner(enc, TransitionEnergy(32), steps=int(cfg.planner_steps))
    policy = RefinementActor(planner, make_skill_actor(2, 32, 2, num_cells=(256,) * 3))
    n, steps = int(cfg.eval_episodes_per_task), cfg.eval_max_steps
    out = {"episodes_batched": 5 * n, "max_episode_steps": steps}
    for name, vectorized in (("batched_vector", True), ("batched_serial", False)):
        r = evaluate_goal_policy(policy, "pointmaze-medium-navigate", episodes_per_task=n, max_episode_steps=steps,
                                 progress=False, vectorized=vectorized)
        out[f"{name}_env_steps_per_second"] = r["env_steps"] / r["seconds"]
    env_steps, seconds = 0, 0.0
    for k in range(int(cfg.eval_single_episodes)):
        r = evaluate_goal_policy(policy, "pointmaze-medium-navigate", episodes_per_task=1, task_ids=[1 + k % 5],
                                 max_episode_steps=steps, seed=k, progress=False, vectorized=False)
        env_steps, seconds = env_steps + r["env_steps"], seconds + r["seconds"]
    out["single_env_steps_per_second"] = env_steps / seconds
    out["speedup"] = out["batched_vector_env_steps_per_second"] / out["single_env_steps_per_second"]
    return out


def run_benchmark(cfg: DictConfig) -> dict:
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    peaks = {"float32": matmul_peak_gflops()}
    if "bfloat16" in cfg.precisions:
        peaks["bfloat16"] = matmul_peak_gflops(dtype=torch.bfloat16)
    res = {"machine": {"platform": platform.platform(), "processor": platform.processor(),
                       "torch_threads": torch.get_num_threads(), "torch": torch.__version__},
           "matmul_peak_gflops": peaks["float32"], "matmul_peak_gflops_by_dtype": peaks, "sizes": {}}
    for name in cfg.sizes:
        size = OmegaConf.load(CONFIG_DIR / "size" / f"{name}.yaml")
        entry = {}
        for loss, bench in (("hilp", bench_hilp), ("ebm", bench_ebm)):
            for precision in cfg.precisions:
                entry[_entry(loss, precision)] = {**bench(size, cfg, precision), "precision": precision}
        entry["planner"] = bench_planner(size, cfg)
        if name in cfg.seed_stack_sizes:
            entry["seed_stack"] = bench_seed_stack(size, cfg)
        gciql_flops = gciql_flops_per_step(size)
        for loss in _loss_entries(entry):
            e = entry[loss]
            e["gflops_per_second"] = e["flops_per_step"] * e["steps_per_second"] / 1e9
            e["fraction_of_peak"] = e["gflops_per_second"] / peaks[e["precision"]]
            agent, ref = cfg.reference[name][loss.split("_")[0]]
            e["reference"] = {"agent": agent, "steps_per_second": ref, "ratio": e["steps_per_second"] / ref}
            if agent == "GCIQL":  # the same comparison per FLOP: our GFLOP/s over the reference's
                e["reference"]["flops_per_step"] = gciql_flops
                e["reference"]["flop_ratio"] = e["gflops_per_second"] / (ref * gciql_flops / 1e9)
        res["sizes"][name] = entry
    res["evaluation"] = bench_eval(cfg)
    return res


def _entry(loss: str, precision: str) -> str:
    return loss if precision == "float32" else f"{loss}_{precision}"


def _loss_entries(entry: dict) -> list[str]:
    return [k for k in entry if k.split("_")[0] in ("hilp", "ebm")]


def to_markdown(res: dict) -> str:
    peaks = res.get("matmul_peak_gflops_by_dtype", {"float32": res["matmul_peak_gflops"]})
    lines = [f"Machine: {res['machine']['platform']}, {res['machine']['torch_threads']} torch threads, "
             "matmul peak (512x512) " + ", ".join(f"{v:.0f} GFLOP/s {k}" for k, v in peaks.items()) + ".", "",
             "| size | loss | precision | steps/s | GFLOP/step | GFLOP/s | % of peak | reference (JAX, steps/s) | ratio "
             "| reference GFLOP/step | ratio per FLOP |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, e in res["sizes"].items():
        for loss in _loss_entries(e):
            x = e[loss]
            ref = x["reference"]
            lines.append(f"| {name} | {loss.split('_')[0]} | {x['precision']} | {x['steps_per_second']:.1f} | "
                         f"{x['flops_per_step'] / 1e9:.2f} | {x['gflops_per_second']:.1f} | "
                         f"{100 * x['fraction_of_peak']:.0f} | {ref['agent']} {ref['steps_per_second']} | "
                         f"{ref['ratio']:.2f} | " + (f"{ref['flops_per_step'] / 1e9:.2f} | {ref['flop_ratio']:.2f} |"
                                                   if "flop_ratio" in ref else "– | – |"))
    lines += ["", "| size | planner decision (ms) |", "|---|---|"]
    for name, e in res["sizes"].items():
        lines.append(f"| {name} | " + ", ".join(f"{k.split('batch')[1]}: {v:.2f}" for k, v in e["planner"].items()) + " |")
    for name, e in res["sizes"].items():
        if "seed_stack" in e:
            x = e["seed_stack"]
            lines.append(f"\nHILP, {x['seeds']} seeds at {name} size: one vmapped SeedStack update "
                         f"{x['stacked_seed_steps_per_second']:.1f} seed-steps/s vs separate updates "
                         f"{x['separate_seed_steps_per_second']:.1f} ({x['gain']:.2f}x).")
    ev = res["evaluation"]
    lines += ["", f"Evaluation ({ev['episodes_batched']} episodes batched, at most {ev['max_episode_steps']} steps): "
              f"vector env {ev['batched_vector_env_steps_per_second']:.0f} env steps/s, SerialEnv "
              f"{ev['batched_serial_env_steps_per_second']:.0f}, one episode at a time "
              f"{ev['single_env_steps_per_second']:.0f} ({ev['speedup']:.1f}x)."]
    return "\n".join(lines)


@hydra.main(config_path="config", config_name="benchmark", version_base="1.3")
def main(cfg: DictConfig) -> None:
    res = run_benchmark(cfg)
    out = Path(HydraConfig.get().runtime.output_dir)
    atomic_write_text(out / "benchmark.json", json.dumps(res, indent=2))
    md = to_markdown(res)
    atomic_write_text(out / "benchmark.md", md)
    print(md)


if __name__ == "__main__":
    main()
