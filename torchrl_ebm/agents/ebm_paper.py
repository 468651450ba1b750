"""The energy planner as the paper trains it: same-trajectory goals only (no value-guided relabelling).

:class:`~torchrl_ebm.agents.EBMAgent` with ``relabel.p_random = 0``: every training goal is a later
state of the same trajectory, the target the latent ``k`` steps ahead; nothing of HILP-Plan's
midpoints is distilled into the energy model. It is its own agent (and method, ``ebm_paper``) so that
the results table reports it as its own row beside the default energy planner, HILP-Plan and HILP,
trained on the same HILP model of the same run folder (``pipeline.py agent=ebm_paper``).
"""
from __future__ import annotations

from torchrl_ebm.agents.ebm import EBMAgent
from torchrl_ebm.agents.registry import register_agent

__all__ = ["EBMPaperAgent"]


@register_agent
class EBMPaperAgent(EBMAgent):
    """The energy planner with trajectory goals only (the paper's training), as its own method.

    Examples:
        >>> EBMPaperAgent.make_config().relabel.p_random
        0.0
        >>> EBMPaperAgent.method_names
        {'ebm_paper': 'EBM planner (paper: trajectory goals)'}
    """

    name = "ebm_paper"
    method_names = {"ebm_paper": "EBM planner (paper: trajectory goals)"}

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config["name"] = cls.name
        config["relabel"]["p_random"] = 0.0  # the paper: same-trajectory goals only
        config["eval"]["compare_hilp"] = False  # HILP is evaluated by the default energy planner's stage
        return config
