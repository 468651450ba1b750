"""The examples run, and do what they claim."""
import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_energy_shaping_in_another_agent_moves_the_plan_to_the_target():
    example = _load("energy_shaping_in_another_agent")
    out = example.main(150, seed=0, verbose=False)
    # Training shapes the composed energy: refinement from z_t now lands nearer z_{t+k} than it did
    # with the untrained energy, and nearer than not moving at all.
    assert out["after"] < out["before"]
    assert out["after"] < 0.5 * out["stay"]


def test_online_fine_tuning_runs_under_torchrls_trainer(compose_cfg, compose_train, tmp_path):
    from torchrl_ebm.agents import load_agent
    from torchrl_ebm.trainers.pipeline import run_pipeline

    cfg = compose_cfg("pipeline_smoke", [f"data_dir={tmp_path / 'data'}", f"cache_dir={tmp_path / 'cache'}",
                                         "with_agents.ebm=[]"])  # an energy model to fine-tune: the default one
    run_pipeline(cfg, tmp_path / "run", compose_stage=compose_train, progress=False)
    example = _load("online_finetune_with_trainer")
    out = example.main(tmp_path / "run" / "ebm" / "ebm_model.pt", out=tmp_path / "online", frames=40,
                       frames_per_batch=20, optim_steps_per_batch=2, episodes=1, max_episode_steps=10, verbose=False)
    assert 0.0 <= out["before"] <= 1.0 and 0.0 <= out["after"] <= 1.0
    assert load_agent(out["model"]).name == "ebm"  # the fine-tuned agent is an ordinary model file
