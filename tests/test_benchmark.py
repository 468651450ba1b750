import sys
from pathlib import Path

from hydra import compose, initialize_config_dir

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
sys.path.insert(0, str(RECIPES))

from benchmark import FlopCounter, run_benchmark, to_markdown  # noqa: E402


def test_flop_counter_counts_a_matmul():
    import torch

    with FlopCounter() as c:
        torch.randn(8, 16) @ torch.randn(16, 4)
    assert c.total == 2 * 8 * 16 * 4


def test_benchmark_runs_at_tiny_size():
    with initialize_config_dir(config_dir=str(RECIPES / "config"), version_base="1.3"):
        cfg = compose("benchmark", overrides=["sizes=[tiny]", "timed_steps=2", "warmup_steps=1", "planner_repeats=2",
                                              "eval_episodes_per_task=1", "eval_max_steps=5", "eval_single_episodes=1", "seed_stack_seeds=2",
                                              "seed_stack_sizes=[tiny]", "ebm_compile=false"])
    res = run_benchmark(cfg)
    tiny = res["sizes"]["tiny"]
    assert tiny["hilp"]["steps_per_second"] > 0 and tiny["hilp"]["flops_per_step"] > 0
    assert set(tiny["planner"]) == {"decision_ms_batch1", "decision_ms_batch250"}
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
    assert ev["batched_vector_env_steps_per_second"] > 0 and ev["speedup"] > 0 and "vector env" in to_markdown(res)
    assert tiny["seed_stack"]["gain"] > 0 and "seed-steps/s" in to_markdown(res)


def test_gciql_reference_flops_by_hand():
    from omegaconf import OmegaConf

    from benchmark import gciql_flops_per_step

    b, w = 1, 8  # one row: no LayerNorm folding in the ensembles (its parameter-sized matmul would count too)

    def mlp(d_in, d_out, forward_only=False):  # Linear(d_in, w) -> Linear(w, d_out); input without grad
        first, last = 2 * b * d_in * w, 2 * b * w * d_out
        fwd = first + last
        return fwd if forward_only else fwd + first + 2 * last  # backward: dW of both, dX of the last only

    expected = (mlp(4, 1, True) + 2 * mlp(6, 1, True)  # V(s', g); target critic (2 members)
                + 2 * mlp(6, 1) + mlp(4, 1) + mlp(4, 4))  # critic (2), value, actor (mean + log-std)
    assert gciql_flops_per_step(OmegaConf.create({"hidden": [w], "batch_size": b})) == expected
