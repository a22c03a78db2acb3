"""Presets that stand for recorded bench runs still are those runs' configs.

``configs/train/maddpg_shared_simple_spread.yaml`` is the original-recipe preset
(``maddpg_simple_spread.yaml``) with the ``--set`` overrides that `bench/ctde_mpe.py` recorded for
its runs (label ``maddpg_spread-shared-h128``, seeds 0-2, in ``bench/results/``), and its own
output directory. This script applies each results file's overrides with the bench script's
own `ctde_mpe.apply_sets` and compares; it exits 1 naming the first difference.

    .venv/bin/python bench/check_presets.py
"""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import RESULTS  # noqa: E402
from bench.ctde_mpe import apply_sets  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED_SPREAD_LABEL = "maddpg_spread-shared-h128"


def _preset(name: str) -> dict:
    return yaml.safe_load((ROOT / "configs" / "train" / name).read_text(encoding="utf-8"))["train"]


def shared_spread_problems() -> list[str]:
    """What keeps maddpg_shared_simple_spread.yaml from being the recipe preset with the recorded overrides."""
    recipe, shared = _preset("maddpg_simple_spread.yaml"), _preset("maddpg_shared_simple_spread.yaml")
    problems = []
    for seed in (0, 1, 2):
        path = RESULTS / f"ctde_mpe_{SHARED_SPREAD_LABEL}_s{seed}.json"
        results = json.loads(path.read_text(encoding="utf-8"))["results"]
        if results["status"] != "finished" or results["seed"] != seed:
            problems.append(f"{path.name}: status {results['status']!r}, seed {results['seed']} (expected a finished run of seed {seed})")
        expected = copy.deepcopy(recipe)
        apply_sets(expected, results["overrides"])
        if {**expected, "out": None} != {**shared, "out": None}:
            keys = sorted(k for k in set(expected) | set(shared) if k != "out" and expected.get(k) != shared.get(k))
            problems.append(f"{path.name}: the recipe preset with its overrides differs from the shared preset in {', '.join(keys)}")
    if shared["trainer_config"].get("shared_parameters") is not True:
        problems.append("maddpg_shared_simple_spread.yaml: trainer_config.shared_parameters is not true")
    if shared.get("out") == recipe.get("out"):
        problems.append("maddpg_shared_simple_spread.yaml: writes into the recipe preset's output directory")
    return problems


def main() -> int:
    """Print each problem; 0 when there is none."""
    problems = shared_spread_problems()
    for problem in problems:
        print(problem)
    if not problems:
        print("maddpg_shared_simple_spread.yaml: the recipe preset with the recorded overrides of seeds 0, 1, 2")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
