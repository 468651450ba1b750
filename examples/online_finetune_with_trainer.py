"""Fine-tune a trained energy planner online, from its own rollouts, under torchrl's ``Trainer``.

Starting from an energy-model file (``ebm_model.pt``, which holds its frozen HILP encoder and skill
actor), a torchrl ``Collector`` runs the planner on one evaluation task; ``ReplayBufferTrainer`` stores
the rollouts in a goal-relabelling replay buffer; each optimisation step trains HILP's skill actor,
critic and value and the energy model on a relabelled batch, with HILP's target-update order kept by
an ``OptimizationStepper`` (``torchrl_ebm.trainers.online``). Afterwards the fine-tuned agent is
evaluated (OGBench protocol) beside the offline one and saved.

    python examples/online_finetune_with_trainer.py --ebm outputs/pipeline/pointmaze-medium-navigate/cpu/seed0/ebm/ebm_model.pt
"""
from __future__ import annotations

import argparse
from pathlib import Path

from torchrl_ebm.agents import load_agent, save_agent
from torchrl_ebm.evaluation import evaluate_goal_policy
from torchrl_ebm.trainers.online import make_online_trainer


def main(ebm: str | Path, *, out: str | Path, task_id: int = 1, frames: int = 20_000, frames_per_batch: int = 1000,
         optim_steps_per_batch: int = 200, episodes: int = 10, max_episode_steps: int | None = None,
         verbose: bool = True) -> dict:
    out = Path(out)
    trainer, agent = make_online_trainer(ebm, task_id=task_id, frames_per_batch=frames_per_batch, total_frames=frames,
                                         optim_steps_per_batch=optim_steps_per_batch, buffer_size=max(frames, 1),
                                         max_episode_steps=max_episode_steps, log_dir=out / "logs")
    evaluate = lambda a: evaluate_goal_policy(a.eval().policy(a.name), a.task, episodes_per_task=episodes,  # noqa: E731
                                              seed=0, max_episode_steps=max_episode_steps, progress=False)
    before = evaluate(load_agent(ebm))
    trainer.train()
    after = evaluate(agent)
    save_agent(out / "ebm_model.pt", agent.eval(), step=agent.step)
    result = {"before": before["overall"], "after": after["overall"], "frames": frames, "model": str(out / "ebm_model.pt")}
    if verbose:
        print(f"EBM planner before fine-tuning {100 * before['overall']:.0f}%, after {100 * after['overall']:.0f}% "
              f"({frames} online frames of task {task_id}; {episodes} episodes per task)")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ebm", required=True, help="an ebm_model.pt")
    parser.add_argument("--out", default="outputs/online_finetune")
    parser.add_argument("--task-id", type=int, default=1)
    parser.add_argument("--frames", type=int, default=20_000)
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    main(args.ebm, out=args.out, task_id=args.task_id, frames=args.frames, episodes=args.episodes)
