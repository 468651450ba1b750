"""The one exception type that torchrl_ebm raises for bad user input."""
from __future__ import annotations

__all__ = ["OGBenchInputError"]


class OGBenchInputError(ValueError):
    """Bad input: a missing/corrupt/mismatched dataset file, an unknown task, a bad config value.

    The message always names the offending file, field or value and says what was expected.
    It subclasses :class:`ValueError` so generic handlers keep working.
    """
