"""The agent registry (by name) and the agent save format."""
from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import sys
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from torchrl_ebm.checkpoint import load_checkpoint, save_checkpoint
from torchrl_ebm.errors import OGBenchInputError

__all__ = ["register_agent", "get_agent", "list_agents", "save_agent", "load_agent", "merge_config",
           "method_names", "file_digest"]

_AGENTS: dict[str, type] = {}
FORMAT = "torchrl_ebm.agent/1"


def register_agent(cls: type) -> type:
    """Class decorator: makes ``cls`` (an :class:`~torchrl_ebm.agents.Agent`) findable by ``cls.name``.

    Its :meth:`~torchrl_ebm.agents.Agent.default_config` is also stored in hydra's ConfigStore as
    ``agent_defaults/<name>``, so a recipe config can start from it
    (``defaults: [/agent_defaults/<name>@agent]``).
    """
    name = getattr(cls, "name", "")
    if not name:
        raise ValueError(f"{cls.__name__} has no name")
    if name in _AGENTS and _AGENTS[name] is not cls and _AGENTS[name].__qualname__ != cls.__qualname__:
        raise ValueError(f"an agent named {name!r} is already registered ({_AGENTS[name].__module__})")
    defaults = cls.default_config()
    if defaults.get("name") != name:
        raise ValueError(f"{cls.__name__}.default_config() must contain name: {name!r}")
    _AGENTS[name] = cls
    try:
        from hydra.core.config_store import ConfigStore

        ConfigStore.instance().store(group="agent_defaults", name=name, node=defaults)
    except ImportError:  # hydra is only needed by the recipes
        pass
    return cls


def _import_plugin(module: str) -> None:
    """Import ``module``: a dotted module name, or the path of a ``.py`` file (an agent kept
    outside any package, e.g. next to a user's configs)."""
    if module.endswith(".py"):
        path = Path(module).expanduser().resolve()
        if not path.is_file():
            raise OGBenchInputError(f"agent module {module}: file not found")
        name = f"torchrl_ebm_plugin_{path.stem}_{hashlib.sha1(str(path).encode()).hexdigest()[:8]}"
        if name in sys.modules:
            return
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    else:
        importlib.import_module(module)


def get_agent(name: str, module: str | None = None) -> type:
    """The agent class registered as ``name``. Built-in agents live in ``torchrl_ebm.agents.<name>``;
    others are imported from ``module`` (a dotted name or a ``.py`` path) first."""
    if name not in _AGENTS:
        if module:
            _import_plugin(module)
        elif importlib.util.find_spec(f"torchrl_ebm.agents.{name}") is not None:
            importlib.import_module(f"torchrl_ebm.agents.{name}")
    if name not in _AGENTS:
        where = f" (after importing {module})" if module else ""
        raise OGBenchInputError(f"unknown agent {name!r}{where}: registered agents are {list_agents()}; an agent "
                                f"outside torchrl_ebm needs agent.module=<module or .py file>")
    return _AGENTS[name]


def list_agents() -> list[str]:
    return sorted(_AGENTS)


def method_names() -> dict[str, str]:
    """``{method: label}`` of every registered agent's evaluation methods."""
    out = {}
    for cls in _AGENTS.values():
        out.update(cls.method_names)
    return out


def merge_config(cls: type, overrides: dict | DictConfig | None, *, task=None) -> DictConfig:
    """``cls.default_config()`` with ``overrides`` merged in; a field the agent does not have is an error.
    (``module``, where an agent outside torchrl_ebm is imported from, is kept as given.)

    With ``task``, the agent's per-task settings (:meth:`~torchrl_ebm.agents.Agent.task_settings`,
    OGBench's per-dataset flags) go in between: they replace defaults, never a field that
    ``overrides`` sets to something other than its default (a goal mixture counts as one field: a
    run that sets any of its probabilities keeps its own). A value equal to the default cannot be
    told from the default: to force it where a rule changes it, turn the rules off
    (``task_settings=false`` in the recipes, ``task=None`` here).
    """
    if OmegaConf.is_config(overrides):  # a node of a run config: its interpolations point into the run
        overrides = OmegaConf.to_container(overrides, resolve=True)
    overrides = OmegaConf.create(overrides if overrides is not None else {})
    module = overrides.pop("module", None) if "module" in overrides else None
    base = OmegaConf.create(cls.default_config())
    OmegaConf.set_struct(base, True)
    try:
        merged = OmegaConf.merge(base, overrides)
    except Exception as err:  # omegaconf's ConfigKeyError names the key
        raise OGBenchInputError(f"agent {cls.name!r}: {str(err).splitlines()[0]} (its config fields: "
                                f"{sorted(base.keys())}, documented in {cls.__module__})") from err
    OmegaConf.set_struct(merged, False)
    if task is not None:
        def own(field: str) -> bool:  # a field the run set to something other than its default
            value = OmegaConf.select(overrides, field)
            return value is not None and value != OmegaConf.select(base, field)

        settings = cls.filter_task_settings(cls.task_settings(task), merged)
        for field, value in settings.items():
            group = field.rsplit(".", 1)[0] if field.endswith(_GROUP_FIELDS) else None
            # a goal mixture is one setting: any of its fields set by the run keeps the run's whole mixture
            if own(field) or (group is not None and any(own(f"{group}.{k}") for k in _GROUP_FIELDS)):
                continue
            OmegaConf.update(merged, field, value, merge=False)
    if module is not None:
        merged.module = module
    return merged


_GROUP_FIELDS = ("p_current", "p_trajectory", "p_random")


@functools.cache
def task_setting_rules() -> tuple[dict, ...]:
    """The rules of ``torchrl_ebm/agents/task_settings.yaml`` (checked once: a bad rule names itself)."""
    path = Path(__file__).with_name("task_settings.yaml")
    rules = OmegaConf.to_container(OmegaConf.load(path))
    for i, rule in enumerate(rules):
        if not isinstance(rule, dict) or not rule.get("tasks") or not set(rule) <= {"tasks", "all", "agents"}:
            raise OGBenchInputError(f"{path}: rule {i} must have `tasks` and only `all` / `agents`, got {rule}")
    return tuple(rules)


def file_digest(path: str | Path) -> str:
    """sha256 of a file (records which model file another agent was trained on)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_agent(path: str | Path, agent, *, step: int, extra: dict | None = None) -> None:
    """The agent's model file (atomic): its name, config, task, step and ``state_dict``."""
    save_checkpoint(path, {
        "format": FORMAT, "agent": agent.name, "module": agent.config.get("module"),
        "config": OmegaConf.to_container(agent.config, resolve=True), "task": agent.task.name, "step": int(step),
        "state_dict": agent.state_dict(), "extras": agent.saved_extras(), **(extra or {}),
    })


def read_agent_file(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise OGBenchInputError(f"{path}: model file not found")
    blob = load_checkpoint(path)
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise OGBenchInputError(f"{path}: not an agent model file written by save_agent (format {FORMAT})")
    return blob


def load_agent(path: str | Path, *, device: str | torch.device = "cpu", config_overrides: dict | None = None):
    """The agent saved at ``path`` (any registered agent), in eval mode on ``device``.

    ``config_overrides`` change evaluation-time fields (e.g. ``{"planner": {"steps": 3}}``).
    """
    blob = read_agent_file(path)
    cls = get_agent(blob["agent"], blob.get("module"))
    config = OmegaConf.create(blob["config"])
    if config_overrides:
        config = merge_config(cls, OmegaConf.merge(config, config_overrides))
    agent = cls.from_saved(config, blob["task"], blob.get("extras", {}), device=device)
    agent.load_state_dict(blob["state_dict"])
    agent.load_extras(blob.get("extras", {}))
    agent.step = blob["step"]
    return agent.to(device).eval()
