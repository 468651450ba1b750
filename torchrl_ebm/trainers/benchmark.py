"""Speed of every registered agent's update, decision latency and batched evaluation (``recipes/benchmark.py``).

Every agent is timed through the same :func:`~torchrl_ebm.trainers.offline.update_step` the trainer
runs, on a synthetic batch of the task's shapes (built with
:meth:`~torchrl_ebm.agents.Agent.for_benchmark`: no dataset, so without dataset-derived steps such
as the energy model's value-guided relabelling). FLOPs are counted with torch's own formulas.
"""
from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import time
import warnings
from collections.abc import Callable

import torch
from omegaconf import DictConfig, ListConfig
from tensordict import TensorDict
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils.flop_counter import flop_registry

from torchrl_ebm.agents import get_agent
from torchrl_ebm.allocator import keep_freed_memory
from torchrl_ebm.cpu import machine_info, mkl_intel_path
from torchrl_ebm.evaluation import evaluate_goal_policy
from torchrl_ebm.objectives import SeedStack
from torchrl_ebm.tasks import get_task
from torchrl_ebm.trainers.offline import loss_terms, update_step
from torchrl_ebm.trainers.runtime import autocast

__all__ = ["FlopCounter", "matmul_peak_gflops", "synthetic_batch", "run_benchmark", "to_markdown",
           "reference_steps_per_second", "reference_cpus"]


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


def synthetic_batch(task, batch_size: int) -> TensorDict:
    """A goal-conditioned TED batch of the task's shapes (random observations, goals, targets,
    actions in [-1, 1], reward -1, not terminated), as the goal-conditioned buffers write it."""
    task = get_task(task)
    b, ob, act = int(batch_size), task.observation_dim, task.action_dim
    return TensorDict({
        "observation": torch.randn(b, ob), "goal": torch.randn(b, ob), "actor_goal": torch.randn(b, ob),
        "target_observation": torch.randn(b, ob), "action": torch.rand(b, act) * 2 - 1,
        "low_actor_goal": torch.randn(b, ob), "high_actor_target": torch.randn(b, ob),
        "next": {"observation": torch.randn(b, ob), "goal": torch.randn(b, ob), "reward": -torch.ones(b, 1),
                 "terminated": torch.zeros(b, 1, dtype=torch.bool), "done": torch.zeros(b, 1, dtype=torch.bool)},
    }, [b])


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


def _agent(run_cfg: DictConfig, seed: int = 0):
    torch.manual_seed(seed)
    cls = get_agent(run_cfg.agent.name, run_cfg.agent.get("module"))
    return cls.for_benchmark(cls.make_config(run_cfg.agent), run_cfg.task, run_cfg.size)


def bench_update(run_cfg: DictConfig, cfg: DictConfig, precision: str) -> dict:
    """One agent's training step as the trainer runs it, at ``train.precision=precision``."""
    agent = _agent(run_cfg)
    update = update_step(agent, agent.make_optimizer(), autocast(precision, torch.device("cpu"), warn=False))
    batch = synthetic_batch(run_cfg.task, run_cfg.train.batch_size)
    rate, flops = _measure(lambda: update(batch.clone()), cfg.warmup_steps, cfg.timed_steps, cfg.timed_rounds)
    return {"steps_per_second": rate, "flops_per_step": flops, "precision": precision}


def bench_seed_stack(run_cfg: DictConfig, cfg: DictConfig) -> dict:
    """S seeds of a stackable agent: one :class:`~torchrl_ebm.objectives.SeedStack` (vmapped) step vs S separate steps."""
    n = int(cfg.seed_stack_seeds)
    batch = synthetic_batch(run_cfg.task, run_cfg.train.batch_size)
    agents = [_agent(run_cfg, s) for s in range(n)]
    stack = SeedStack(agents, loss_terms)
    opt = agents[0].make_optimizer(stack.parameters())
    tau, before = agents[0].soft_update_tau, agents[0].soft_update_before_optimizer_step

    def stacked_step():
        stacked = torch.stack([a.prepare(batch.clone()) for a in agents])
        opt.zero_grad()
        sum(v.sum() for v in stack(stacked).values()).backward()
        if before and tau is not None:
            stack.soft_update(tau)
        opt.step()
        if not before and tau is not None:
            stack.soft_update(tau)

    separate = [_agent(run_cfg, s) for s in range(n)]
    updates = [update_step(a, a.make_optimizer()) for a in separate]

    def separate_steps():
        for update in updates:
            update(batch.clone())

    stacked_rate, _ = _measure(stacked_step, cfg.warmup_steps, cfg.timed_steps, cfg.timed_rounds)
    separate_rate, _ = _measure(separate_steps, cfg.warmup_steps, cfg.timed_steps, cfg.timed_rounds)
    return {"seeds": n, "stacked_seed_steps_per_second": n * stacked_rate,
            "separate_seed_steps_per_second": n * separate_rate, "gain": stacked_rate / separate_rate}


def bench_decision(run_cfg: DictConfig, cfg: DictConfig) -> dict:
    """Milliseconds per decision of the agent's default evaluation policy, at each batch size: the
    median over ``timed_rounds`` rounds of ``decision_repeats`` calls each (a neighbour's burst on a
    shared machine inflates one round, not the median)."""
    agent = _agent(run_cfg).eval()
    policy, task = agent.policy(), get_task(run_cfg.task)
    out = {}
    with torch.no_grad():
        for b in cfg.decision_batches:
            td = TensorDict(observation=torch.randn(b, task.observation_dim), goal=torch.randn(b, task.observation_dim),
                            batch_size=[b])
            for _ in range(5):
                policy(td.clone())
            rounds = []
            for _ in range(max(1, int(cfg.timed_rounds))):
                start = time.perf_counter()
                for _ in range(cfg.decision_repeats):
                    policy(td.clone())
                rounds.append(1000 * (time.perf_counter() - start) / cfg.decision_repeats)
            out[f"decision_ms_batch{b}"] = statistics.median(rounds)
    return out


def bench_eval(run_cfg: DictConfig, cfg: DictConfig) -> dict:
    """Env steps/s of the OGBench protocol with the agent's default policy: 5 x N episodes batched
    (:class:`~torchrl_ebm.envs.OGBenchVectorEnv`, and a ``SerialEnv`` of wrapped envs) vs episodes
    run one at a time with the wrapped TorchRL env, as a user would loop over episodes (the rate is
    per env step, so the episode count does not matter)."""
    policy, task = _agent(run_cfg).eval().policy(), run_cfg.task
    n, steps = int(cfg.eval_episodes_per_task), cfg.eval_max_steps
    out = {"agent": run_cfg.agent.name, "episodes_batched": 5 * n, "max_episode_steps": steps}
    for name, vectorized in (("batched_vector", True), ("batched_serial", False)):
        r = evaluate_goal_policy(policy, task, episodes_per_task=n, max_episode_steps=steps, progress=False,
                                 vectorized=vectorized)
        out[f"{name}_env_steps_per_second"] = r["env_steps"] / r["seconds"]
    env_steps, seconds = 0, 0.0
    for k in range(int(cfg.eval_single_episodes)):
        r = evaluate_goal_policy(policy, task, episodes_per_task=1, task_ids=[1 + k % 5], max_episode_steps=steps,
                                 seed=k, progress=False, vectorized=False)
        env_steps, seconds = env_steps + r["env_steps"], seconds + r["seconds"]
    out["single_env_steps_per_second"] = env_steps / seconds
    out["speedup"] = out["batched_vector_env_steps_per_second"] / out["single_env_steps_per_second"]
    return out


def _entry(agent: str, precision: str) -> str:
    return agent if precision == "float32" else f"{agent}_{precision}"


def reference_cpus(threads: int | None) -> list[int] | None:
    """The CPUs the JAX reference is pinned to for a ``threads`` budget: the first ``threads`` of this
    process's allowed CPUs (None: no budget, or no CPU affinity on this platform)."""
    if not threads or not hasattr(os, "sched_getaffinity"):
        return None
    return sorted(os.sched_getaffinity(0))[: int(threads)]


def reference_steps_per_second(ref: DictConfig, agent: str, size: str, threads: int | None = None) -> dict:
    """OGBench's own JAX ``agent`` timed now, on this machine, by ``ref.script`` (``update_throughput.py``
    of ``../shared/reference/jax_reference``) run with ``ref.python`` (an interpreter with jax, flax,
    optax, distrax, ml_collections) and ``PYTHONPATH=ref.impls`` (OGBench's ``impls/``), as a subprocess:
    ``{"agent", "size", "steps_per_s", "cpus"}``, or ``{"error": ...}`` when it fails.

    With ``threads`` (the budget ours runs at), the subprocess is pinned to ``threads`` CPUs
    (:func:`reference_cpus`; ``cpus`` records them) besides XLA's thread flags: the flags alone do not
    confine XLA (on a 2-core machine its GCIQL update ran 47-50 steps/s with or without
    ``intra_op_parallelism_threads=1``, 30-33 pinned to one core), so a 1-thread comparison without the pin
    gave the reference two cores."""
    env = {**os.environ, "PYTHONPATH": str(ref.impls), "JAX_PLATFORMS": "cpu"}
    if threads:  # the same thread budget as ours
        env["XLA_FLAGS"] = (f"--xla_cpu_multi_thread_eigen={'true' if threads > 1 else 'false'} "
                            f"intra_op_parallelism_threads={threads}")
    cpus = reference_cpus(threads)
    if cpus is not None and len(cpus) < int(threads):
        warnings.warn(f"threads={threads} but only {len(cpus)} CPUs are available: the reference is pinned to {cpus}")
    # pinned by narrowing this thread's CPU mask while the child starts (it inherits the mask), then restoring
    # it: thread-safe, unlike a preexec_fn in a process that already runs torch's threads
    saved = os.sched_getaffinity(0) if cpus else None
    try:
        if cpus:
            os.sched_setaffinity(0, cpus)
        done = subprocess.run([str(ref.python), str(ref.script), agent, size], env=env, cwd=str(ref.impls),
                              capture_output=True, text=True, timeout=float(ref.get("timeout_s", 600)))
    except (OSError, subprocess.TimeoutExpired) as err:
        return {"agent": agent, "size": size, "error": f"{type(err).__name__}: {err}"}
    finally:
        if saved is not None:
            os.sched_setaffinity(0, saved)
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not lines:
        return {"agent": agent, "size": size, "error": (done.stderr.strip().splitlines() or ["no output"])[-1]}
    try:
        out = json.loads(lines[-1])
        float(out["steps_per_s"])
    except (ValueError, KeyError, TypeError) as err:
        return {"agent": agent, "size": size, "error": f"unreadable output {lines[-1][:200]!r} ({err})"}
    return {**out, "cpus": cpus}


def _reference_ready(ref: DictConfig | None) -> str | None:
    """None when the JAX reference is set up, else why not (said in the results instead of a ratio)."""
    if not ref or not ref.get("python"):
        return "the JAX reference is not set up (reference.python / impls / script): no ratios in this run"
    for field in ("python", "impls", "script"):
        if not ref.get(field) or not os.path.exists(str(ref.get(field))):
            return f"reference.{field}={ref.get(field)} does not exist: no ratios in this run"
    return None


def _compared(ref_cfg: DictConfig | None, name: str) -> list[str]:
    """The reference agents ``name`` is compared with (``reference.compare``: a name or a list)."""
    if not ref_cfg:
        return []
    value = (ref_cfg.get("compare") or {}).get(name)
    if value is None:
        return []
    return [str(v) for v in value] if isinstance(value, (list, tuple, ListConfig)) else [str(value)]


def run_benchmark(cfg: DictConfig, compose_run: Callable[[list[str]], DictConfig]) -> dict:
    """Every agent of ``cfg.agents`` at every size of ``cfg.sizes``; ``compose_run(overrides)`` gives the
    training config of ``agent=<name> size=<size>`` (plus ``cfg.agent_overrides[<name>]``).

    With the JAX reference set up (``cfg.reference``), each agent's reference (``reference.compare``:
    OGBench's agent of the same name, or the comparable one) is timed right after ours, in this run,
    and the ratios are ours over it; per FLOP, the reference's FLOPs per step are those of our agent of
    the reference's name at the same size (the same networks), when it is timed in this run. The
    matmul peak is measured before and after: a machine whose speed changed during the run shows it.
    """
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    peaks = {"float32": matmul_peak_gflops()}
    if "bfloat16" in cfg.precisions:
        peaks["bfloat16"] = matmul_peak_gflops(dtype=torch.bfloat16)
    ref_cfg = cfg.get("reference")
    not_ready = _reference_ready(ref_cfg)
    res = {"machine": {**machine_info(), "platform": platform.platform(), "processor": platform.processor(),
                       "torch_threads": torch.get_num_threads(),
                       "mkl_intel_path": mkl_intel_path(), "keep_freed_memory": keep_freed_memory()},
           "matmul_peak_gflops": peaks["float32"], "matmul_peak_gflops_by_dtype": peaks, "sizes": {},
           "reference": {"status": not_ready or "timed in this run", "runs": {}}}
    runs, reference_cache = {}, {}
    for size in cfg.sizes:
        entry = {"decision": {}}
        for name in cfg.agents:
            run = compose_run([f"agent={name}", f"size={size}", f"task={cfg.task}",
                               *[f"agent.{o}" for o in (cfg.agent_overrides or {}).get(name, [])]])
            runs[(size, name)] = run
            for precision in cfg.precisions:
                e = bench_update(run, cfg, precision)
                e["gflops_per_second"] = e["flops_per_step"] * e["steps_per_second"] / 1e9
                e["fraction_of_peak"] = e["gflops_per_second"] / peaks[precision]
                entry[_entry(name, precision)] = e
            for ref_agent in _compared(ref_cfg, name):
                if not_ready is None and size in ("cpu", "paper"):
                    key = f"{ref_agent}/{size}"
                    if key not in reference_cache:
                        reference_cache[key] = reference_steps_per_second(ref_cfg, ref_agent, size,
                                                                          threads=int(cfg.threads) if cfg.threads else None)
                    res["reference"]["runs"][key] = reference_cache[key]
            entry["decision"][name] = bench_decision(run, cfg)
            if size in cfg.seed_stack_sizes and get_agent(name).stackable:
                entry.setdefault("seed_stack", {})[name] = bench_seed_stack(run, cfg)
        for name in cfg.agents:  # ratios once every agent of the size is timed (per-FLOP needs the namesake)
            for ref_agent in _compared(ref_cfg, name):
                ref = res["reference"]["runs"].get(f"{ref_agent}/{size}")
                if ref is None or "steps_per_s" not in ref:
                    continue
                for precision in cfg.precisions:
                    e = entry[_entry(name, precision)]
                    rate = float(ref["steps_per_s"])
                    r = {"agent": ref_agent, "steps_per_second": rate, "ratio": e["steps_per_second"] / rate}
                    namesake = entry.get(ref_agent)  # our float32 agent of the reference's name: the same networks
                    if namesake is not None:
                        r["flops_per_step"] = namesake["flops_per_step"]
                        r["flop_ratio"] = e["gflops_per_second"] / (rate * namesake["flops_per_step"] / 1e9)
                    e.setdefault("reference", r)  # the first comparison; every one under "references"
                    e.setdefault("references", {})[ref_agent] = r
        res["sizes"][size] = entry
    if cfg.get("eval_agent"):  # its run config, composed here when the agent was not timed above
        key = (cfg.sizes[0], cfg.eval_agent)
        run = runs.get(key) or compose_run([f"agent={cfg.eval_agent}", f"size={cfg.sizes[0]}", f"task={cfg.task}",
                                            *[f"agent.{o}" for o in (cfg.agent_overrides or {}).get(cfg.eval_agent, [])]])
        res["evaluation"] = bench_eval(run, cfg)
    res["matmul_peak_gflops_after"] = matmul_peak_gflops()
    return res


def to_markdown(res: dict) -> str:
    peaks = res.get("matmul_peak_gflops_by_dtype", {"float32": res["matmul_peak_gflops"]})
    lines = [f"Machine: {res['machine']['platform']}, {res['machine']['torch_threads']} torch threads, "
             "matmul peak (512x512) " + ", ".join(f"{v:.0f} GFLOP/s {k}" for k, v in peaks.items())
             + (f" before, {res['matmul_peak_gflops_after']:.0f} GFLOP/s float32 after" if "matmul_peak_gflops_after" in res
                else "") + ".",
             *([f"MKL's Intel path (torchrl_ebm.cpu): {'on' if mkl['active'] else 'off'} ({mkl['reason']})."]
               if (mkl := res["machine"].get("mkl_intel_path")) else []),
             f"Reference (OGBench's JAX agents): {res.get('reference', {}).get('status', 'not set up')}"
             + (f", pinned to CPU(s) {', '.join(map(str, pinned))} (the torch thread budget)."
                if (pinned := next((r.get("cpus") for r in res.get("reference", {}).get("runs", {}).values()
                                    if r.get("cpus")), None)) else "."), "",
             "| size | agent | precision | steps/s | GFLOP/step | GFLOP/s | % of peak | reference (JAX, steps/s) | ratio "
             "| reference GFLOP/step | ratio per FLOP |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for size, e in res["sizes"].items():
        for key, x in e.items():
            if key in ("decision", "seed_stack"):
                continue
            ref = x.get("reference")
            ref_cols = (f"{ref['agent'].upper()} {ref['steps_per_second']:.2f} | {ref['ratio']:.2f} | " if ref else "– | – | ")
            ref_cols += (f"{ref['flops_per_step'] / 1e9:.2f} | {ref['flop_ratio']:.2f} |" if ref and "flop_ratio" in ref
                         else "– | – |")
            lines.append(f"| {size} | {key.split('_bfloat16')[0]} | {x['precision']} | {x['steps_per_second']:.1f} | "
                         f"{x['flops_per_step'] / 1e9:.2f} | {x['gflops_per_second']:.1f} | "
                         f"{100 * x['fraction_of_peak']:.0f} | " + ref_cols)
    for size, e in res["sizes"].items():
        for key, x in e.items():
            for agent, r in list((x.get("references") or {}).items())[1:] if isinstance(x, dict) else []:
                lines.append(f"\n{size} {key}: also {agent.upper()} {r['steps_per_second']:.2f} steps/s, ratio "
                             f"{r['ratio']:.2f}" + (f", per FLOP {r['flop_ratio']:.2f}" if "flop_ratio" in r else ""))
    for key, r in res.get("reference", {}).get("runs", {}).items():
        if "error" in r:
            lines.append(f"\nReference {key} failed: {r['error']}")
    lines += ["", "| size | agent | decision of its default policy (ms, by batch size) |", "|---|---|---|"]
    for size, e in res["sizes"].items():
        for agent, d in e["decision"].items():
            lines.append(f"| {size} | {agent} | " + ", ".join(f"{k.split('batch')[1]}: {v:.2f}" for k, v in d.items())
                         + " |")
    for size, e in res["sizes"].items():
        for agent, x in e.get("seed_stack", {}).items():
            lines.append(f"\n{agent}, {x['seeds']} seeds at {size} size: one vmapped SeedStack update "
                         f"{x['stacked_seed_steps_per_second']:.1f} seed-steps/s vs separate updates "
                         f"{x['separate_seed_steps_per_second']:.1f} ({x['gain']:.2f}x).")
    ev = res.get("evaluation")
    if ev is None:  # eval_agent: null
        return "\n".join(lines)
    lines += ["", f"Evaluation ({ev['agent']}, {ev['episodes_batched']} episodes batched, at most "
              f"{ev['max_episode_steps']} steps): vector env {ev['batched_vector_env_steps_per_second']:.0f} env "
              f"steps/s, SerialEnv {ev['batched_serial_env_steps_per_second']:.0f}, one episode at a time "
              f"{ev['single_env_steps_per_second']:.0f} ({ev['speedup']:.1f}x)."]
    return "\n".join(lines)
