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


_CONFIG_PAGE = ROOT / "docs" / "config.md"


def _config_sections() -> dict[str, str]:
    """docs/config.md's ``## `<file>` `` sections by file name."""
    text = _CONFIG_PAGE.read_text()
    heads = [(m.group(1), m.start()) for m in re.finditer(r"^## `([^`]+)`", text, re.MULTILINE)]
    return {name: text[start:(heads[i + 1][1] if i + 1 < len(heads) else len(text))]
            for i, (name, start) in enumerate(heads)}


def _leaf_fields(config: dict, prefix: str = ""):
    for key, value in config.items():
        if isinstance(value, dict) and value:
            yield from _leaf_fields(value, f"{prefix}{key}.")
        else:
            yield prefix + key


def _named(section: str, field: str, root: str = "") -> bool:
    """Whether a table row or text names ``field`` or a group above it (`` `a.b` ``, `` `a.b.*` ``, `` `a.b`, ...``)."""
    parts = field.split(".")
    return any(re.search("`" + re.escape(root + ".".join(parts[:i])) + r"(`|\.\*`|,)", section)
               for i in range(1, len(parts) + 1))


@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "recipes" / "config").glob("*.yaml")
                                        if p.stem != "published_ogbench"))
def test_every_recipe_config_field_is_documented(name):
    """docs/config.md promises every field of every recipe config: each one (or its group) is named in the
    file's section (published_ogbench.yaml is data, the table's published columns, not a recipe config)."""
    import yaml

    sections = _config_sections()
    assert f"{name}.yaml" in sections, f"docs/config.md has no section for recipes/config/{name}.yaml"
    config = {k: v for k, v in yaml.safe_load((ROOT / "recipes" / "config" / f"{name}.yaml").read_text()).items()
              if k not in ("defaults", "hydra")}
    missing = [f for f in _leaf_fields(config) if not _named(sections[f"{name}.yaml"], f)]
    assert not missing, f"docs/config.md's {name}.yaml section does not name {missing}"


@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "recipes" / "config" / "agent").glob("*.yaml")))
def test_every_agent_field_is_documented(name):
    """Each agent's ``default_config()`` fields are named in its docs/config.md section (``agent.<field>``);
    ``ebm_paper`` documents its changed defaults and refers to ``ebm``'s section for the rest."""
    from torchrl_ebm.agents import get_agent

    sections = _config_sections()
    assert f"agent/{name}.yaml" in sections, f"docs/config.md has no section for recipes/config/agent/{name}.yaml"
    text = sections[f"agent/{name}.yaml"] + (sections["agent/ebm.yaml"] if name == "ebm_paper" else "")
    fields = [f for f in _leaf_fields(get_agent(name).default_config()) if f != "name"]
    missing = [f for f in fields if not _named(text, f, root="agent.")]
    assert not missing, f"docs/config.md's agent/{name}.yaml section does not name agent.{missing}"
