"""The documentation builds (mkdocs --strict) and its API pages name real, exported objects."""
import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api"
DIRECTIVE = re.compile(r"^:::\s+(\S+)", re.MULTILINE)
SUBPACKAGES = ("data", "envs", "modules", "objectives", "planning", "evaluation", "viz", "agents", "trainers",
               "experts")


def _identifiers(page: Path) -> list[str]:
    return DIRECTIVE.findall(page.read_text())


def _resolve(identifier: str):
    """Import the longest importable module prefix of ``identifier``, then walk the attributes."""
    parts = identifier.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(identifier)


def test_mkdocs_build_strict(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings_handlers.python")
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"),
                           "-d", str(site)], cwd=ROOT, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    html = (site / "api" / "objectives" / "index.html").read_text()
    assert "EnergyShapingLoss" in html
    assert "Shapes an energy into a convex-like basin" in html  # the docstring itself was rendered


@pytest.mark.parametrize("page", sorted(API.glob("*.md")), ids=lambda p: p.name)
def test_api_identifiers_import(page):
    identifiers = _identifiers(page)
    assert identifiers, f"{page} has no ::: blocks"
    for identifier in identifiers:
        _resolve(identifier)  # raises ImportError / AttributeError for a stale name


@pytest.mark.parametrize("name", SUBPACKAGES)
def test_api_page_covers_all_exports(name):
    module = importlib.import_module(f"torchrl_ebm.{name}")
    documented = {i.rsplit(".", 1)[1] for i in _identifiers(API / f"{name}.md")}
    missing = [n for n in module.__all__ if n not in documented]
    assert not missing, f"docs/api/{name}.md lacks ::: blocks for {missing}"


def _commands(recipe: str):
    """``(page, argv)`` of every ``python recipes/<recipe>.py ...`` line of the README's and docs' bash blocks."""
    import shlex

    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        inside = False
        for line in page.read_text().splitlines():
            if line.startswith("```"):
                inside = line.strip() in ("```bash", "```sh")
                continue
            line = line.split(" #", 1)[0].strip().rstrip("\\").strip()
            if inside and line.startswith(f"python recipes/{recipe}.py"):
                yield page.name, shlex.split(line)[2:]


def test_every_recipe_named_in_the_docs_exists():
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for name in re.findall(r"python recipes/(\w+)\.py", page.read_text()):
            assert (ROOT / "recipes" / f"{name}.py").is_file(), f"{page.name}: recipes/{name}.py does not exist"


@pytest.mark.parametrize("recipe", ["train", "evaluate", "pipeline", "benchmark", "table", "table_cost", "generate_dataset"])
def test_the_documented_commands_compose(recipe, compose_cfg):
    """Every documented command line's overrides name fields its config has (hydra composes it)."""
    checked = 0
    for page, argv in _commands(recipe):
        if "-m" in argv or any("searchpath" in a for a in argv):
            continue  # a sweep, or a config folder of the user's own
        name = recipe
        if "--config-name" in argv:
            i = argv.index("--config-name")
            name, argv = argv[i + 1], argv[:i] + argv[i + 2:]
        overrides = [a for a in argv if not a.startswith("-") and not a.startswith("hydra.")]
        try:
            compose_cfg(name, overrides)
        except Exception as err:  # noqa: BLE001  (report the page and the command)
            raise AssertionError(f"{page}: python recipes/{recipe}.py {' '.join(argv)}: {err}") from err
        checked += 1
    assert checked > 0 or recipe in ("generate_dataset",)


def test_the_documented_toy_agent_is_the_one_the_tests_train():
    doc = (ROOT / "docs" / "agents.md").read_text().split("## A complete toy agent")[1]
    code = doc.split("```python\n")[1].split("```")[0]
    tested = (ROOT / "tests" / "test_agents.py").read_text().split("TOY_AGENT = '''")[1].split("'''")[0]
    assert code.strip() == tested.split('one file."""\n', 1)[1].strip()
