"""A diagnostic, not part of the library: where each agent's training step spends its time, by operator category.

For each agent named on the command line it builds the update as the trainer runs it (``update_step`` on the
benchmark's synthetic batch, cpu size, pointmaze shapes, 1 torch thread), times 3 rounds of 30 steps (the median
round is ``wall_ms``), counts the FLOPs of one step, then runs 30 steps under the torch profiler and sums the
operators' self time into matmuls (``mm``, ``bmm``, ``addmm``, ``baddbmm``), GELU (forward and backward), LayerNorm
(forward and backward) and every other aten operator; ``python_and_dispatch_est`` is the wall time left over
(the interpreter, tensordict and module calls, autograd bookkeeping: an estimate, the profiler's own overhead
counts against the operators). Run it alone on the machine, pinned to one core for a 1-thread figure:

    taskset -c 0 python recipes/reference/profile_updates.py gcbc gcivl gciql crl hiql qrl hilp [--out FILE]

usage: profile_updates.py AGENT [AGENT ...] [--out FILE]
"""
import json
import sys
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from torch.profiler import ProfilerActivity, profile

import torchrl_ebm.agents  # noqa: F401  (the built-in agents' defaults)
from torchrl_ebm.agents import get_agent
from torchrl_ebm.trainers.benchmark import FlopCounter, synthetic_batch
from torchrl_ebm.trainers.offline import update_step

_CONFIG = Path(__file__).resolve().parents[1] / "config"
_MATMUL = {"aten::mm", "aten::bmm", "aten::addmm", "aten::baddbmm"}


def profile_update(name: str, steps: int = 30) -> dict:
    with initialize_config_dir(config_dir=str(_CONFIG), version_base="1.3"):
        run_cfg = compose("train", overrides=[f"agent={name}", "task=pointmaze-medium-navigate", "size=cpu"])
    torch.manual_seed(0)
    cls = get_agent(run_cfg.agent.name)
    agent = cls.for_benchmark(cls.make_config(run_cfg.agent), run_cfg.task, run_cfg.size)  # the benchmark's agent
    update = update_step(agent, agent.make_optimizer())
    batch = synthetic_batch(run_cfg.task, run_cfg.train.batch_size)
    for _ in range(15):
        update(batch.clone())
    with FlopCounter() as counter:
        update(batch.clone())
    walls = []
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(steps):
            update(batch.clone())
        walls.append((time.perf_counter() - start) / steps * 1e3)
    wall = sorted(walls)[1]
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            update(batch.clone())
    cats = {"matmul": 0.0, "gelu": 0.0, "layernorm": 0.0, "other_ops": 0.0}
    for event in prof.key_averages():
        if not event.key.startswith("aten::"):
            continue
        ms = event.self_cpu_time_total / 1e3 / steps
        key = ("matmul" if event.key in _MATMUL else "gelu" if "gelu" in event.key
               else "layernorm" if "layer_norm" in event.key else "other_ops")
        cats[key] += ms
    return {"wall_ms": round(wall, 2), "gflop": round(counter.total / 1e9, 3),
            "matmul_gflops": round(counter.total / 1e9 / (cats["matmul"] / 1e3), 1),
            **{k: round(v, 2) for k, v in cats.items()},
            "python_and_dispatch_est": round(max(0.0, wall - sum(cats.values())), 2)}


def main(argv: list[str]) -> None:
    out = None
    if "--out" in argv:
        i = argv.index("--out")
        out, argv = argv[i + 1], argv[:i] + argv[i + 2:]
    if not argv:
        sys.exit(__doc__)
    torch.set_num_threads(1)
    res = {}
    for name in argv:
        res[name] = profile_update(name)
        print(name, res[name], flush=True)
    if out:
        Path(out).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
