"""The one offline trainer: any registered agent, one seed or several seeds as one vmapped model."""
from __future__ import annotations

import contextlib
import json
import time
import warnings
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict
from torchrl.checkpoint import Checkpoint, GlobalRNGState, StateDictCheckpointAdapter
from torchrl.record.loggers import get_logger
from tqdm.auto import tqdm

from torchrl_ebm.agents import Agent, file_digest, get_agent, merge_config, OfflineData, read_agent_file, save_agent
from torchrl_ebm.allocator import keep_freed_memory
from torchrl_ebm.checkpoint import atomic_write_text
from torchrl_ebm.cpu import machine_info, mkl_intel_path
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.evaluation import evaluate_goal_policy
from torchrl_ebm.objectives import SeedStack
from torchrl_ebm.tasks import get_task
from torchrl_ebm.trainers.checks import check_agent_config, check_run_config
from torchrl_ebm.trainers.publish import check_published, code_version, copy_published, read_json
from torchrl_ebm.trainers.runtime import autocast, log_metrics, MetricMeans, resolve_device, seed_everything

_RNG = GlobalRNGState()

__all__ = ["OfflineTrainer", "train", "evaluate_agent", "save_rollout_figures", "model_file", "flat_evaluation",
           "update_step", "loss_terms"]


def model_file(run_dir: str | Path, agent_name: str) -> Path:
    """Where a finished run keeps its agent: ``<run>/<agent>_model.pt``."""
    return Path(run_dir) / f"{agent_name}_model.pt"


def flat_evaluation(final: dict) -> dict[str, float]:
    """Scalars of an evaluation result for the logger (success per method and task, Spearman)."""
    out = {}
    if "latent_maze_correlation" in final:
        out["eval/latent_maze_spearman"] = final["latent_maze_correlation"]["spearman"]
    for method, result in final.items():
        if isinstance(result, dict) and "per_task" in result:
            out[f"eval/{method}/overall_success"] = result["overall"]
            out.update({f"eval/{method}/{k}_success": v for k, v in result["per_task"].items()})
    return out


#: episodes per task whose paths the final evaluation draws (``figures/rollouts_<method>.png`` in the run folder)
ROLLOUT_FIGURE_EPISODES = 10


def save_rollout_figures(final: dict, task, out_dir: Path, *, title: str = "", name: str = "rollouts_{method}.png"
                         ) -> dict[str, Path]:
    """Pops each method's ``"paths"`` from an evaluation result (:func:`evaluate_agent` with ``record_paths``) and
    saves ``out_dir / name.format(method=...)`` (:func:`~torchrl_ebm.viz.plot_rollouts`); returns ``{method: path}``."""
    from torchrl_ebm.viz import plot_rollouts, save_figure

    saved = {}
    for method, result in final.items():
        paths = result.pop("paths", None) if isinstance(result, dict) else None
        if paths:
            n = len(next(iter(paths.values()))["success"])
            fig = plot_rollouts(paths, task.layout(), title=f"{task.name}: {method}, the first {n} evaluation episodes "
                                                            f"of each task{title} (green: reached the goal)")
            saved[method] = save_figure(fig, Path(out_dir) / name.format(method=method))
    return saved


def evaluate_agent(agent: Agent, data: OfflineData, *, episodes_per_task: int, seed: int,
                   max_episode_steps: int | None = None, methods: list[str] | None = None,
                   progress: bool = True, record_paths: int = 0) -> dict:
    """Every evaluation policy of ``agent`` on the task's evaluation tasks (OGBench protocol, through
    :func:`~torchrl_ebm.evaluation.evaluate_goal_policy`, the same episodes for each), then the
    agent's :meth:`~torchrl_ebm.agents.Agent.evaluation_extras`. Runs in eval mode and in a forked
    RNG: evaluating changes neither the model nor the training's random stream, and gives what
    ``recipes/evaluate.py`` gives on the saved model. ``record_paths``: each method's result also holds
    the ``"paths"`` of its first ``record_paths`` episodes per task (see ``evaluate_goal_policy``)."""
    with torch.random.fork_rng(), _eval_mode(agent):
        out = {}
        for name, policy in agent.policies(data, methods):
            out[name] = evaluate_goal_policy(policy, agent.task, episodes_per_task=episodes_per_task, seed=seed,
                                             max_episode_steps=max_episode_steps, progress=progress,
                                             record_paths=record_paths)
        out.update(agent.evaluation_extras(data, seed=seed))
    return out


@contextlib.contextmanager
def _eval_mode(module: torch.nn.Module):
    """``module.eval()`` inside, its previous mode restored after: validation and evaluation never
    change the model (no spectral-norm power iterations, no replay-buffer writes)."""
    training = module.training
    module.eval()
    try:
        yield module
    finally:
        module.train(training)


def update_step(agent: Agent, optimizer: torch.optim.Optimizer, precision=contextlib.nullcontext):
    """The training step: ``batch -> detached loss terms and diagnostics``. ``agent.prepare``, the
    loss under ``precision()`` (a context factory, :func:`~torchrl_ebm.trainers.autocast`), backward,
    then the target update before or after the optimizer step as the agent says."""
    before = agent.soft_update_before_optimizer_step

    def update(batch):
        batch = agent.prepare(batch)
        optimizer.zero_grad(set_to_none=True)
        with precision():
            out = agent.loss(batch)
            total = sum(v for k, v in out.items() if k.startswith("loss_"))
        total.backward()
        if before:
            agent.soft_update()
        optimizer.step()
        if not before:
            agent.soft_update()
        return out.detach()

    return update


def loss_terms(agent: Agent, batch) -> TensorDict:
    """Only the ``loss_*`` entries of ``agent.loss(batch)`` (what a seed stack maps over seeds)."""
    out = agent.loss(batch)
    return out.select(*[k for k in out.keys() if k.startswith("loss_")])


class _State:
    """Plain run state (step, config signature, per-seed RNG streams) as a checkpoint component."""

    def __init__(self, **values):
        self.values = values

    def state_dict(self) -> dict:
        return dict(self.values)

    def load_state_dict(self, state: dict) -> None:
        self.values.update(state)


def _checkpoint(**components) -> Checkpoint:
    """A :class:`torchrl.checkpoint.Checkpoint` (atomic directory, manifest with versions) whose
    components are each one ``torch.save`` payload (tensors shared by several modules of an agent,
    e.g. an encoder read by two losses, are stored once)."""
    checkpoint = Checkpoint()
    for name, component in components.items():
        checkpoint.register(name, component, adapter=StateDictCheckpointAdapter("torch"))
    return checkpoint


class OfflineTrainer:
    """Trains one registered agent offline on an OGBench dataset; resumable.

    ``cfg`` is a run config (``recipes/config/train.yaml``): ``task`` (null: the one the agent's
    required model was trained on), ``seed`` (or ``seeds``: a list trained as one vmapped
    :class:`~torchrl_ebm.objectives.SeedStack`, for agents whose loss draws no random numbers),
    ``device``, ``data`` (folders), ``train`` (steps, batch size, intervals, precision, resume,
    stop_after), ``eval`` (interval, episodes), ``logger`` and ``agent`` (the agent's own config,
    ``agent.name`` selecting it in the registry, ``agent.module`` importing one defined elsewhere).

    The run folder gets ``config.yaml``; ``checkpoints/last`` (a :class:`torchrl.checkpoint.Checkpoint`:
    agent, optimizer, global RNG, step and the config signature, written atomically every
    ``train.checkpoint_interval`` steps and on ``stop_after``); CSV logs (torchrl loggers; the config
    logged as hyperparameters); ``<agent>_model.pt`` and ``results.json`` when finished. A run is
    resumed only with the config it was started with (evaluation-only fields may change). With
    ``seeds`` the per-seed files go to ``<run>/seed<s>/``.

    Each step: ``batch = agent.prepare(sample)``; ``loss = sum(agent.loss(batch)["loss_*"])`` under
    ``train.precision``; backward; the agent's target update before or after the optimizer step,
    as the agent says.
    """

    def __init__(self, cfg: DictConfig, run_dir: str | Path, *, progress: bool = True):
        self.cfg, self.run_dir, self.progress = cfg, Path(run_dir), progress
        check_run_config(cfg)  # bad values are refused before anything is written
        self.agent_cls = get_agent(cfg.agent.name, cfg.agent.get("module"))
        self.agent_cfg = merge_config(self.agent_cls, cfg.agent)
        self.seeds = None if cfg.get("seeds") is None else [int(s) for s in cfg.seeds]
        if self.seeds is not None:
            if not self.seeds or len(set(self.seeds)) != len(self.seeds):
                raise OGBenchInputError(f"seeds must be a non-empty list of distinct integers, got {self.seeds}")
            if not self.agent_cls.stackable:
                raise OGBenchInputError(f"agent {self.agent_cls.name!r} cannot train several seeds as one vmapped "
                                        f"model (its loss draws random numbers); run one seed per process")
        for field, needed in self.agent_cls.requires.items():
            if not self.agent_cfg.get(field):
                raise OGBenchInputError(f"agent {self.agent_cls.name!r} needs agent.{field}=<{needed}_model.pt> "
                                        f"(train it with agent={needed})")
        task = cfg.task or self.agent_cls.resolve_task(self.agent_cfg)
        if not task:
            raise OGBenchInputError(f"agent {self.agent_cls.name!r}: no task given (task=...)")
        self.task = get_task(task)
        if cfg.get("task_settings", True):  # OGBench's per-task settings beneath the run's own fields
            plain = self.agent_cfg
            self.agent_cfg = merge_config(self.agent_cls, cfg.agent, task=self.task)
            self.task_settings = {f: OmegaConf.select(self.agent_cfg, f) for f in self.agent_cls.task_settings(self.task)
                                  if OmegaConf.select(self.agent_cfg, f) != OmegaConf.select(plain, f)}
        else:
            self.task_settings = {}
        check_agent_config(self.agent_cfg, self.agent_cls.name)
        self.agent_cls.goal_sampling(self.agent_cfg)  # goal probabilities / discounts checked here too
        self._check_requirements()
        self.device = resolve_device(cfg.device)
        self.precision = autocast(str(cfg.train.precision), self.device)  # refused before anything is written

    # --- setup ---------------------------------------------------------------------------
    def _check_requirements(self) -> None:
        """Every model file the agent builds on exists, is of the agent it needs, and of this task."""
        self.required = {}
        for field, needed in self.agent_cls.requires.items():
            path = self.agent_cfg.get(field)
            blob = read_agent_file(path)
            if blob["agent"] != needed:
                raise OGBenchInputError(f"agent.{field}={path} is a {blob['agent']!r} model, expected {needed!r}")
            if blob["task"] != self.task.name:
                raise OGBenchInputError(f"agent.{field}={path} was trained on {blob['task']}, not on {self.task.name}")
            self.required[field] = {"agent": needed, "path": str(Path(path).resolve()), "sha256": file_digest(path)}

    def signature(self) -> str:
        """The config entries a resumed run must share with the one it resumes."""
        agent = OmegaConf.to_container(self.agent_cfg, resolve=True)
        for field in self.agent_cls.evaluation_fields:
            agent.pop(field, None)
        sub = {"task": self.task.name, "seed": self.seeds if self.seeds is not None else self.cfg.seed,
               "data": OmegaConf.to_container(self.cfg.data, resolve=True), "agent": agent,
               "batch_size": int(self.cfg.train.batch_size), "precision": str(self.cfg.train.precision)}
        return json.dumps(sub, sort_keys=True)

    def _data(self) -> OfflineData:
        dc = self.cfg.data
        return OfflineData.for_training(self.task, batch_size=int(self.cfg.train.batch_size),
                                        goal_sampling=self.agent_cls.goal_sampling(self.agent_cfg),
                                        data_dir=dc.data_dir, cache_dir=dc.cache_dir,
                                        generate_if_missing=bool(dc.generate_if_missing))

    def _build(self, data: OfflineData) -> Agent:
        return self.agent_cls(self.agent_cfg, self.task, data=data, device=self.device).to(self.device)

    def _logger(self, run_dir: Path):
        if not self.cfg.logger.backend:
            return None
        logger = get_logger(self.cfg.logger.backend, logger_name=str(run_dir), experiment_name="logs")
        # the agent as trained (OGBench's per-task settings merged in), as results.json records it; the
        # run's config.yaml keeps the composed config (what a finished pipeline stage is compared with)
        logger.log_hparams({**OmegaConf.to_container(self.cfg, resolve=True),
                            "agent": OmegaConf.to_container(self.agent_cfg, resolve=True)})
        return logger

    def _start(self) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.run_dir / "config.yaml", OmegaConf.to_yaml(self.cfg, resolve=True))

    def _resume(self, checkpoint: Checkpoint, path: Path) -> int:
        """Loads ``checkpoint`` from ``path`` if it exists (and ``train.resume``); returns the step."""
        if not (self.cfg.train.resume and Checkpoint.is_checkpoint(path)):
            return 0
        saved = _State()
        _checkpoint(run=saved).load(path, components=["run"])
        if saved.values["signature"] != self.signature():
            raise OGBenchInputError(
                f"{path}: this checkpoint was written with a different config (task/seed/data/agent/batch size/"
                f"precision); resume with the original config, pass train.resume=false to start over, or choose "
                f"another hydra.run.dir")
        checkpoint.load(path)
        print(f"resumed from {path} at step {saved.values['step']}")
        return int(saved.values["step"])

    # --- the loop ------------------------------------------------------------------------
    def _loop(self, *, step, sample, update, checkpoint, logger, validate=None, periodic=None) -> tuple[int, bool]:
        """Each step ``update(sample())``; logs, validation, periodic evaluation and checkpoints at their
        intervals; returns ``(step, stopped_early)`` (``train.stop_after`` steps in this invocation)."""
        tc, total = self.cfg.train, int(self.cfg.train.steps)
        eval_interval = int(self.cfg.eval.get("interval") or 0)
        means, start_step, start_time = MetricMeans(), step, time.perf_counter()
        shown = self.agent_cls.progress_metrics
        bar = tqdm(total=total, initial=step, desc=f"{self.agent_cls.name} {self.task.name}"
                   + (f" x{len(self.seeds)} seeds" if self.seeds else ""), disable=not self.progress)
        try:
            while step < total:
                means.add(update(sample()))
                step += 1
                bar.update(1)
                if step % tc.log_interval == 0 or step == total:
                    metrics = means.pop()
                    metrics["time/steps_per_second"] = (step - start_step) / (time.perf_counter() - start_time)
                    log_metrics(logger, metrics, step)
                    bar.set_postfix({k: f"{metrics[m]:.3f}" for k, m in shown.items() if m in metrics})
                if validate is not None and tc.val_interval and (step % tc.val_interval == 0 or step == total):
                    log_metrics(logger, {f"val/{k}": v for k, v in validate().items()}, step)
                if periodic is not None and eval_interval and step % eval_interval == 0 and step < total:
                    periodic(step)
                if step % tc.checkpoint_interval == 0 or step == total:
                    checkpoint(step)
                if tc.stop_after and step - start_step >= tc.stop_after and step < total:
                    checkpoint(step)
                    return step, True
        finally:
            bar.close()
        return step, False

    def _evaluate(self, agent: Agent, data: OfflineData, seed: int, progress: bool, figures_dir: Path | None = None
                  ) -> dict:
        """The evaluation; with ``figures_dir`` (the final one) also the rollout figures of the first
        :data:`ROLLOUT_FIGURE_EPISODES` episodes per task (recording them changes no episode)."""
        ec = self.cfg.eval
        out = evaluate_agent(agent, data, episodes_per_task=int(ec.episodes_per_task), seed=seed,
                             max_episode_steps=ec.max_episode_steps, progress=progress,
                             record_paths=ROLLOUT_FIGURE_EPISODES if figures_dir is not None else 0)
        if figures_dir is not None:
            try:
                save_rollout_figures(out, self.task, figures_dir, title=f", seed {seed}")
            except Exception as err:  # a figure never costs a finished training its results
                warnings.warn(f"the rollout figures of {self.task.name} were not drawn ({type(err).__name__}: {err})")
            for result in out.values():
                if isinstance(result, dict):
                    result.pop("paths", None)
        return out

    def _recorded_config(self, seed: int) -> dict:
        """The config results.json records: the run's, with this seed and the agent as trained."""
        return {**OmegaConf.to_container(self.cfg, resolve=True), "seed": seed,
                "agent": OmegaConf.to_container(self.agent_cfg, resolve=True)}

    def _published_path(self, seed: int) -> Path:
        size = self.cfg.get("size", {}).get("name") or "nosize"
        return Path(self.cfg.publish_dir) / self.agent_cls.name / self.task.name / size / f"seed{seed}" / "results.json"

    def _published(self) -> dict | None:
        """The published results of every seed of this run when ``publish_dir`` holds them all (trained with
        these settings, else an error naming what differs), or None (then the run trains)."""
        if not self.cfg.get("publish_dir"):
            return None
        seeds = [self.cfg.seed] if self.seeds is None else list(self.seeds)
        found = {s: read_json(self._published_path(s)) for s in seeds}
        for s, rec in found.items():  # every published seed is checked, also when others are missing
            if rec is None:
                continue
            path = self._published_path(s)
            check_published(path, self._recorded_config(s), rec.get("config", {}), tuple(self.agent_cls.requires))
            for field, info in self.required.items():  # the model it builds on: the same file content
                if (rec.get("requires") or {}).get(field, {}).get("sha256") != info["sha256"]:
                    raise OGBenchInputError(
                        f"{path} was trained on another {info['agent']} model than agent.{field}={info['path']} "
                        f"(sha256 differs); use another publish_dir, or delete that file to redo the run")
        if any(r is None for r in found.values()):
            return None  # trains every seed (the published ones again, with the same settings)
        versions = sorted({str((r.get("code") or {}).get("commit", "unrecorded"))[:10] for r in found.values()})
        print(f"{self.agent_cls.name} {self.task.name} seed(s) {seeds}: published in {self.cfg.publish_dir} "
              f"with these settings (code {', '.join(versions)}); not redone")
        return found[self.cfg.seed] if self.seeds is None else found

    def _publish(self, out: dict) -> None:
        if not self.cfg.get("publish_dir"):
            return
        runs = {self.cfg.seed: self.run_dir} if self.seeds is None else {s: self.run_dir / f"seed{s}" for s in out}
        for s, run in runs.items():
            (dst,) = copy_published({"results.json": run / "results.json"}, self._published_path(s).parent)
            print(f"published {dst}")

    def _results(self, agent: Agent, run_dir: Path, seed: int, step: int, final: dict, **extra) -> dict:
        results = {
            "task": self.task.name, "agent": agent.name, "method": agent.name, "seed": seed,
            "size": self.cfg.get("size", {}).get("name"), "steps": step, "batch_size": int(self.cfg.train.batch_size),
            **agent.extra_results(), **extra, "requires": self.required, "checkpoint": str(model_file(run_dir, agent.name)),
            "task_settings": self.task_settings, "threads": torch.get_num_threads(),
            "mkl_intel_path": mkl_intel_path()["active"], "keep_freed_memory": keep_freed_memory()["active"],
            "final": final,
            "config": self._recorded_config(seed),  # the agent as trained
            "code": code_version(), "machine": machine_info(),
        }
        atomic_write_text(run_dir / "results.json", json.dumps(results, indent=2))
        return results

    # --- one seed ------------------------------------------------------------------------
    def train(self) -> dict:
        """Trains (or resumes) the run; returns its results (``{"stopped_at": step}`` after ``stop_after``).

        With ``publish_dir``: a run whose every seed is published there (trained with these settings) is
        not redone (its published results are returned), and a finished run's results.json files are
        copied there (:mod:`torchrl_ebm.trainers.publish`)."""
        published = self._published()
        if published is not None:
            return published
        out = self._train_one() if self.seeds is None else self._train_stack()
        if "stopped_at" not in out:
            self._publish(out)
        return out

    def _train_one(self) -> dict:
        cfg, device = self.cfg, self.device
        self._start()
        seed_everything(cfg.seed)
        data = self._data()
        agent = self._build(data)
        optimizer = agent.make_optimizer()
        path, run = self.run_dir / "checkpoints" / "last", _State(signature=self.signature(), step=0)
        checkpoint = _checkpoint(agent=agent, optimizer=optimizer, rng=GlobalRNGState(), run=run)
        step = self._resume(checkpoint, path)

        def save(at_step: int) -> None:
            run.values["step"] = at_step
            checkpoint.save(path)

        update = update_step(agent, optimizer, self.precision)

        def validate():
            with torch.random.fork_rng(), _eval_mode(agent):
                val = MetricMeans()
                for _ in range(cfg.train.val_batches):
                    batch = agent.prepare(data.val_buffer.sample().to(device))
                    with self.precision():
                        val.add(agent.validation_loss(batch))
            return val.pop()

        history = run.values.setdefault("history", [])  # checkpointed: a resumed run keeps its evaluations

        def periodic(at_step: int):
            result = self._evaluate(agent, data, cfg.seed, progress=False)
            history.append({"step": at_step, **result})
            log_metrics(logger, flat_evaluation(result), at_step)

        logger = self._logger(self.run_dir)
        start = time.perf_counter()
        step, stopped = self._loop(step=step, sample=lambda: data.train_buffer.sample().to(device, non_blocking=True),
                                   update=update, checkpoint=save, logger=logger, validate=validate, periodic=periodic)
        if stopped:
            return {"stopped_at": step}
        seconds = time.perf_counter() - start
        save_agent(model_file(self.run_dir, agent.name), agent, step=step)
        final = self._evaluate(agent, data, cfg.seed, progress=self.progress, figures_dir=self.run_dir / "figures")
        log_metrics(logger, flat_evaluation(final), step)
        return self._results(agent, self.run_dir, cfg.seed, step, final, train_seconds_this_run=seconds,
                             history=history)

    # --- several seeds -------------------------------------------------------------------
    def _train_stack(self) -> dict:
        """``seeds`` as one :class:`~torchrl_ebm.objectives.SeedStack`. Each seed consumes its own RNG
        stream exactly as a separate run with that seed does (model init, then per step: the batch,
        then :meth:`~torchrl_ebm.agents.Agent.prepare`'s draws), so seed ``s`` gets the data order and
        numbers of that run (up to float rounding of batched matmuls). No validation batches; periodic
        evaluations (``eval.interval``) evaluate each seed's current parameters (``history``)."""
        device, seeds = self.device, self.seeds
        self._start()
        data = self._data()  # opened once: building the buffers draws no random numbers
        agents, streams = [], []
        for s in seeds:  # the same RNG consumption as a single run before its first step
            seed_everything(s)
            agents.append(self._build(data))
            streams.append(_RNG.state_dict())
        stack = SeedStack(agents, loss_terms)
        optimizer = agents[0].make_optimizer(stack.parameters())  # elementwise (Adam): S separate optimizers
        path = self.run_dir / "checkpoints" / "last"
        run = _State(signature=self.signature(), step=0, streams=streams)
        checkpoint = _checkpoint(stack=stack, optimizer=optimizer, run=run)
        step = self._resume(checkpoint, path)
        streams = run.values["streams"]

        def sample() -> TensorDict:
            parts = []
            for i, agent in enumerate(agents):
                _RNG.load_state_dict(streams[i])
                parts.append(agent.prepare(data.train_buffer.sample().to(device)))
                streams[i] = _RNG.state_dict()
            return torch.stack(parts)  # [S, B]

        before, tau = agents[0].soft_update_before_optimizer_step, agents[0].soft_update_tau

        def update(batch):
            optimizer.zero_grad(set_to_none=True)
            with self.precision():
                out = stack(batch)
            sum(v.sum() for v in out.values()).backward()
            if before and tau is not None:
                stack.soft_update(tau)
            optimizer.step()
            if not before and tau is not None:
                stack.soft_update(tau)
            return out.detach().mean(0)  # the mean over seeds is logged

        def save(at_step: int) -> None:
            run.values["step"] = at_step
            checkpoint.save(path)

        histories = run.values.setdefault("histories", {s: [] for s in seeds})  # checkpointed: kept on resume

        def periodic(at_step: int):  # each seed's current parameters, evaluated as its own run would be
            for i, s in enumerate(seeds):
                _RNG.load_state_dict(streams[i])  # its own stream (the evaluation forks it: left unchanged)
                result = self._evaluate(stack.load_into(i, agents[i]), data, s, progress=False)
                histories[s].append({"step": at_step, **result})
                log_metrics(logger, {f"seed{s}/{k}": v for k, v in flat_evaluation(result).items()}, at_step)

        logger = self._logger(self.run_dir)
        start = time.perf_counter()
        step, stopped = self._loop(step=step, sample=sample, update=update, checkpoint=save, logger=logger,
                                   periodic=periodic)
        if stopped:
            return {"stopped_at": step}
        seconds = time.perf_counter() - start
        out = {}
        for i, s in enumerate(seeds):
            agent = stack.load_into(i, agents[i])
            _RNG.load_state_dict(streams[i])  # evaluate from this seed's stream, as its own run would
            run = self.run_dir / f"seed{s}"
            save_agent(model_file(run, agent.name), agent, step=step)
            final = self._evaluate(agent, data, s, progress=self.progress, figures_dir=run / "figures")
            log_metrics(logger, {f"seed{s}/{k}": v for k, v in flat_evaluation(final).items()}, step)
            out[s] = self._results(agent, run, s, step, final, history=histories[s],
                                   trained_with={"seed_stack": seeds, "train_seconds_all_seeds": seconds})
        return out


def train(cfg: DictConfig, run_dir: str | Path, *, progress: bool = True) -> dict:
    """``OfflineTrainer(cfg, run_dir).train()``."""
    return OfflineTrainer(cfg, run_dir, progress=progress).train()
