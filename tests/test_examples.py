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
