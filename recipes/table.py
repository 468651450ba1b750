"""Collect many runs' results.json into the results table (tasks x methods, mean ± std over seeds).

    python recipes/table.py 'runs=[outputs/pipeline/**/results.json]' out=outputs/table
    python recipes/table.py 'runs=[results/**/results.json]' docs=docs/results.md   (the docs' table, from the committed runs)
    python recipes/table.py 'runs=[results/**/results.json]' 'validation=[results/validation/**/*.json]'   (+ validation.md)

Accepts pipeline and train.py results; the methods are every registered agent's evaluation methods.
Writes table.md, table.csv, the success-vs-maze-size plot and the per-category bar plot; published
OGBench baselines are added as reference columns.
"""
from __future__ import annotations

import glob
from pathlib import Path

import hydra
import yaml
from omegaconf import DictConfig

from torchrl_ebm.agents import method_names
from torchrl_ebm.viz import build_table
from torchrl_ebm.checkpoint import atomic_write_text
from torchrl_ebm.viz.table import validation_lines, write_docs_section

PUBLISHED = Path(__file__).resolve().parent / "config" / "published_ogbench.yaml"


@hydra.main(config_path="config", config_name="table", version_base="1.3")
def main(cfg: DictConfig) -> None:
    info = build_table(list(cfg.runs), cfg.out, cfg.only_size, names=method_names(),
                       published=yaml.safe_load(PUBLISHED.read_text()))
    print((Path(cfg.out) / "table.md").read_text())
    if cfg.get("validation"):  # the settings compared on the validation pairs
        files = sorted({p for g in cfg.validation for p in glob.glob(g, recursive=True)})
        lines = validation_lines(files)
        if lines:
            atomic_write_text(Path(cfg.out) / "validation.md", "\n".join(lines))
        print("\n".join(lines) or f"no validation files match {list(cfg.validation)}: no validation.md")
    if cfg.get("docs"):
        print(f"wrote the table section of {write_docs_section(cfg.docs, cfg.out, list(cfg.runs))}")
    print(f"{len(info['files'])} result files")


if __name__ == "__main__":
    main()
