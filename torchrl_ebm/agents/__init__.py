"""Agents as library objects: one file per agent, a registry by name, one save format.

``get_agent("hilp")`` returns :class:`HILPAgent`; ``load_agent(path)`` rebuilds any saved agent.
A new agent is one file (a subclass of :class:`Agent` decorated with :func:`register_agent`) and
one recipe config (``recipes/config/agent/<name>.yaml``); nothing else is edited to train,
evaluate, tabulate and benchmark it.
"""
from torchrl_ebm.agents.base import Agent, goal_sampling_from_config, OfflineData
from torchrl_ebm.agents.registry import file_digest, get_agent, list_agents, load_agent, merge_config, \
    method_names, read_agent_file, register_agent, save_agent
from torchrl_ebm.agents.hilp import HILPAgent  # noqa: I001
from torchrl_ebm.agents.ebm import EBMAgent, resolve_goal_radius


def _register_builtin_agents() -> None:
    """Imports every agent file of this package, so each registers itself (and its config defaults)."""
    import importlib
    import pkgutil

    for info in pkgutil.iter_modules(__path__):
        if info.name not in ("base", "registry") and not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")


_register_builtin_agents()

__all__ = ["Agent", "OfflineData", "HILPAgent", "EBMAgent", "register_agent", "get_agent", "list_agents",
           "load_agent", "save_agent", "read_agent_file", "merge_config", "method_names", "file_digest",
           "goal_sampling_from_config", "resolve_goal_radius"]
