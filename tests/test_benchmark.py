"""The benchmark: every registered agent's update timed through the trainer's step, FLOPs counted by hand."""
import torch
from omegaconf import OmegaConf

from torchrl_ebm.trainers.benchmark import FlopCounter, gciql_flops_per_step, run_benchmark, to_markdown


def test_flop_counter_counts_a_matmul():
    with FlopCounter() as c:
        torch.randn(8, 16) @ torch.randn(16, 4)
    assert c.total == 2 * 8 * 16 * 4


def test_benchmark_runs_at_tiny_size(compose_cfg, compose_train):
    cfg = compose_cfg("benchmark", ["sizes=[tiny]", "timed_steps=2", "warmup_steps=1", "decision_repeats=2",
                                    "eval_episodes_per_task=1", "eval_max_steps=5", "eval_single_episodes=1",
                                    "seed_stack_seeds=2", "seed_stack_sizes=[tiny]",
                                    'agent_overrides.ebm=["loss.min_steps=3","loss.max_steps=3","compile=false"]'])
    res = run_benchmark(cfg, compose_train)
    tiny = res["sizes"]["tiny"]
    assert tiny["hilp"]["steps_per_second"] > 0 and tiny["hilp"]["flops_per_step"] > 0
    assert set(tiny["decision"]) == {"hilp", "ebm", "gcbc", "gcivl"} and tiny["gcbc"]["steps_per_second"] > 0
    assert "reference" not in tiny["gcbc"]  # no reference rate configured for it
    assert set(tiny["decision"]["ebm"]) == {"decision_ms_batch1", "decision_ms_batch250"}
    assert tiny["hilp_bfloat16"]["precision"] == "bfloat16" and tiny["hilp_bfloat16"]["steps_per_second"] > 0
    # the same update is counted whatever the precision; the reference ratio is steps/s over GCIQL's
    assert tiny["hilp_bfloat16"]["flops_per_step"] == tiny["hilp"]["flops_per_step"]
    ref = tiny["hilp"]["reference"]
    assert ref["agent"] == "GCIQL" and abs(ref["ratio"] - tiny["hilp"]["steps_per_second"] / 70) < 1e-9
    per_flop = tiny["hilp"]["gflops_per_second"] / (70 * ref["flops_per_step"] / 1e9)
    assert abs(ref["flop_ratio"] - per_flop) < 1e-9 and "flop_ratio" not in tiny["ebm"]["reference"]
    md = to_markdown(res)
    assert "| tiny | hilp | float32 |" in md and "| tiny | hilp | bfloat16 |" in md and "| tiny | ebm | float32 |" in md
    assert tiny["ebm_bfloat16"]["flops_per_step"] == tiny["ebm"]["flops_per_step"] and "| tiny | ebm | bfloat16 |" in md
    assert tiny["ebm_bfloat16"]["reference"]["agent"] == "CRL"
    ev = res["evaluation"]
    assert ev["agent"] == "ebm" and ev["batched_vector_env_steps_per_second"] > 0 and ev["speedup"] > 0
    assert "vector env" in md and set(tiny["seed_stack"]) == {"hilp", "gcbc", "gcivl"}  # the energy loss is not stackable
    assert tiny["seed_stack"]["hilp"]["gain"] > 0 and "seed-steps/s" in md


def test_gciql_reference_flops_by_hand():
    b, w = 1, 8  # one row: no LayerNorm folding in the ensembles (its parameter-sized matmul would count too)

    def mlp(d_in, d_out, forward_only=False):  # Linear(d_in, w) -> Linear(w, d_out); input without grad
        first, last = 2 * b * d_in * w, 2 * b * w * d_out
        fwd = first + last
        return fwd if forward_only else fwd + first + 2 * last  # backward: dW of both, dX of the last only

    expected = (mlp(4, 1, True) + 2 * mlp(6, 1, True)  # V(s', g); target critic (2 members)
                + 2 * mlp(6, 1) + mlp(4, 1) + mlp(4, 4))  # critic (2), value, actor (mean + log-std)
    assert gciql_flops_per_step(OmegaConf.create({"hidden": [w], "batch_size": b})) == expected
