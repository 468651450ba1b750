"""The benchmark: every registered agent's update timed through the trainer's step, FLOPs counted by hand."""
import os
import sys

import pytest
import torch
from omegaconf import OmegaConf

from torchrl_ebm.trainers.benchmark import FlopCounter, reference_cpus, reference_steps_per_second, run_benchmark, \
    to_markdown


def test_flop_counter_counts_a_matmul():
    with FlopCounter() as c:
        torch.randn(8, 16) @ torch.randn(16, 4)
    assert c.total == 2 * 8 * 16 * 4


def _tiny(compose_cfg, *extra):
    return compose_cfg("benchmark", ["sizes=[tiny]", "timed_steps=2", "warmup_steps=1", "decision_repeats=2",
                                     "eval_episodes_per_task=1", "eval_max_steps=5", "eval_single_episodes=1",
                                     "seed_stack_seeds=2", "seed_stack_sizes=[tiny]",
                                     'agent_overrides.ebm=["loss.min_steps=3","loss.max_steps=3","compile=false"]',
                                     *extra])


def test_benchmark_runs_every_agent_at_tiny_size(compose_cfg, compose_train):
    res = run_benchmark(_tiny(compose_cfg), compose_train)
    tiny = res["sizes"]["tiny"]
    agents = {"hilp", "ebm", "gcbc", "gcivl", "gciql", "crl", "hiql", "qrl"}
    assert set(tiny["decision"]) == agents
    assert all(tiny[a]["steps_per_second"] > 0 and tiny[a]["flops_per_step"] > 0 for a in agents)
    assert "not set up" in res["reference"]["status"] and "reference" not in tiny["gciql"]  # no stored rates
    assert set(tiny["decision"]["ebm"]) == {"decision_ms_batch1", "decision_ms_batch250"}
    assert tiny["hilp_bfloat16"]["precision"] == "bfloat16" and tiny["hilp_bfloat16"]["steps_per_second"] > 0
    assert tiny["hilp_bfloat16"]["flops_per_step"] == tiny["hilp"]["flops_per_step"]  # the same update counted
    md = to_markdown(res)
    assert "| tiny | hilp | float32 |" in md and "| tiny | hilp | bfloat16 |" in md and "| tiny | ebm | float32 |" in md
    assert "not set up" in md and res["matmul_peak_gflops_after"] > 0
    ev = res["evaluation"]
    assert ev["agent"] == "ebm" and ev["batched_vector_env_steps_per_second"] > 0 and ev["speedup"] > 0
    assert "vector env" in md and set(tiny["seed_stack"]) == agents - {"ebm"}  # the energy loss is not stackable
    assert tiny["seed_stack"]["hilp"]["gain"] > 0 and "seed-steps/s" in md


def test_the_reference_is_timed_in_the_run_and_ratios_come_from_it(compose_cfg, compose_train, tmp_path):
    # a stand-in for update_throughput.py: prints the JSON line the real one prints
    script = tmp_path / "update_throughput.py"
    script.write_text("import sys, json\nrates = {'gciql': 4.0, 'crl': 2.0, 'hiql': 8.0}\n"
                      "print(json.dumps({'agent': sys.argv[1], 'size': sys.argv[2], 'steps_per_s': rates[sys.argv[1]]}))\n")
    cfg = _tiny(compose_cfg, "sizes=[cpu]", "agents=[gciql,hilp,crl]", "precisions=[float32]", "seed_stack_sizes=[]",
                "eval_agent=gcbc", "timed_steps=1", "timed_rounds=1", "warmup_steps=0",  # gcbc: not timed, composed for the evaluation
                f"reference.python={sys.executable}", f"reference.impls={tmp_path}", f"reference.script={script}")
    res = run_benchmark(cfg, compose_train)
    cpu = res["sizes"]["cpu"]
    assert res["reference"]["runs"]["gciql/cpu"]["steps_per_s"] == 4.0
    for ours, theirs, rate in (("gciql", "gciql", 4.0), ("hilp", "gciql", 4.0), ("crl", "crl", 2.0)):
        ref = cpu[ours]["reference"]
        assert ref["agent"] == theirs and abs(ref["ratio"] - cpu[ours]["steps_per_second"] / rate) < 1e-9
        # per FLOP against the reference agent's FLOPs, counted on our agent of that name
        assert ref["flops_per_step"] == cpu[theirs]["flops_per_step"]
    assert abs(cpu["gciql"]["reference"]["flop_ratio"] - cpu["gciql"]["reference"]["ratio"]) < 1e-9
    # HILP is compared with HIQL too (listed in reference.compare): timed in the same run, its own ratio
    assert abs(cpu["hilp"]["references"]["hiql"]["ratio"] - cpu["hilp"]["steps_per_second"] / 8.0) < 1e-9
    assert "GCIQL 4.00" in to_markdown(res) and res["evaluation"]["agent"] == "gcbc"
    assert res["machine"]["mkl_intel_path"]["reason"] and "MKL's Intel path" in to_markdown(res)
    from torchrl_ebm.cpu import machine_info  # the CPU named as every other record of a time names it

    assert machine_info().items() <= res["machine"].items()
    broken = _tiny(compose_cfg, "sizes=[cpu]", "agents=[gcbc]", "precisions=[float32]", "seed_stack_sizes=[]",
                   "eval_agent=null", "timed_steps=1", "timed_rounds=1", "warmup_steps=0",
                   f"reference.python={sys.executable}", f"reference.impls={tmp_path}", f"reference.script={script}")
    out = run_benchmark(broken, compose_train)  # the stand-in knows no gcbc: the failure is reported, not a ratio
    assert "error" in out["reference"]["runs"]["gcbc/cpu"] and "reference" not in out["sizes"]["cpu"]["gcbc"]
    assert "Reference gcbc/cpu failed" in to_markdown(out)
    assert "evaluation" not in out and "Evaluation" not in to_markdown(out)  # eval_agent: null


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="CPU affinity is Linux-only")
def test_the_reference_runs_on_as_many_cpus_as_ours(tmp_path):
    """A thread budget pins the reference's process to that many CPUs (XLA's flags alone do not confine it)."""
    script = tmp_path / "update_throughput.py"  # reports the CPUs it may run on as its rate
    script.write_text("import os, sys, json\nprint(json.dumps({'agent': sys.argv[1], 'size': sys.argv[2], "
                      "'steps_per_s': len(os.sched_getaffinity(0))}))\n")
    ref = OmegaConf.create({"python": sys.executable, "impls": str(tmp_path), "script": str(script)})
    one = reference_steps_per_second(ref, "gciql", "cpu", threads=1)
    assert one["steps_per_s"] == 1 and one["cpus"] == reference_cpus(1) and len(one["cpus"]) == 1
    free = reference_steps_per_second(ref, "gciql", "cpu")
    assert free["steps_per_s"] == len(os.sched_getaffinity(0)) and free["cpus"] is None
