"""Records tests/data/pipeline_smoke_reference.json: the smoke pipeline's numbers that tests/test_pipeline.py
checks (model and checkpoint tensors as sum / norm / first values, alpha, the k-step radius, success rates,
episode lengths, the Spearman correlation, the basin statistics, the planner settings).

    python tests/data/record_pipeline_smoke.py      (only when a change is meant to change these numbers)
"""
from __future__ import annotations

import glob
import json
import math
import tempfile
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from torchrl_ebm.trainers.pipeline import run_pipeline

OUT = Path(__file__).with_name("pipeline_smoke_reference.json")
CONFIG_DIR = Path(__file__).resolve().parents[2] / "recipes" / "config"


def compose_config(name: str, overrides: list[str]):
    import torchrl_ebm.agents  # noqa: F401  (the built-in agents' defaults)

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(name, overrides=list(overrides))


def fingerprints(state: dict, prefix: str) -> dict:
    out = {}
    for name, t in state.items():
        if name.startswith(prefix) and isinstance(t, torch.Tensor) and t.is_floating_point():
            t = t.double()
            out[name[len(prefix):]] = [t.sum().item(), t.norm().item(), t.flatten()[:3].tolist()]
    return out


def checkpoint_state(stage_dir: Path) -> dict:
    (path,) = glob.glob(str(stage_dir / "checkpoints" / "last" / "components" / "*-agent" / "state.pt"))
    return torch.load(path, weights_only=True)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cfg = compose_config("pipeline_smoke", [f"data_dir={tmp / 'data'}", f"cache_dir={tmp / 'cache'}"])
        res = run_pipeline(cfg, tmp / "run", compose_stage=lambda o: compose_config("train", o), progress=False)
        run = tmp / "run"
        hilp = torch.load(run / "hilp" / "hilp_model.pt", weights_only=False)
        ebm = torch.load(run / "ebm" / "ebm_model.pt", weights_only=False)
        hilp_last, ebm_last = checkpoint_state(run / "hilp"), checkpoint_state(run / "ebm")
        record = {
            "hilp_model": {"encoder": fingerprints(hilp["state_dict"], "encoder."),
                           "actor": fingerprints(hilp["state_dict"], "actor.")},
            "ebm_model": {"energy": fingerprints(ebm["state_dict"], "energy."),
                          "alpha": math.exp(ebm["state_dict"]["loss_module.log_alpha"].item()),
                          "target_radius": ebm["extras"]["target_radius"]},
            "hilp_last": {"hilbert_loss": fingerprints(hilp_last, "hilbert_loss."),
                          "skill_loss": fingerprints(hilp_last, "skill_loss.")},
            "ebm_last": {"loss": fingerprints(ebm_last, "loss_module.")},
            "evaluation": {m: {k: res["evaluation"][m][k] for k in ("per_task", "overall", "episode_lengths")}
                           for m in ("hilp", "ebm")},
            "latent_maze_spearman": res["latent_maze_spearman"], "basin": res["basin"], "planner": res["planner"],
        }
    OUT.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
