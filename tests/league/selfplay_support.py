"""What the self-play league tests share: a league's comparable state, and a run killed after round 1 and resumed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from league.selfplay import SelfPlayLeague


def comparable(league: SelfPlayLeague) -> dict[str, Any]:
    """Everything a league's rounds decided, without wall-clock times: history, members, payoffs, steps, round."""
    history = [{k: v for k, v in e.items() if k != "wall_time"} for e in league.history]
    members = [[{**m.metadata(), "created_at": None, "policy": m.policy} for m in p] for p in league.populations]
    return {"history": history, "members": members, "payoffs": {k: v.tolist() for k, v in league.payoffs.to_arrays().items()},
            "steps": league.learner_steps, "round": league.round}


def whole_and_resumed(config: Any, tmp_path: Path) -> tuple[SelfPlayLeague, SelfPlayLeague]:
    """The league of `config` run to its end in one go, and the same league killed after round 1 and resumed from disk."""
    whole = SelfPlayLeague.create(config, tmp_path / "whole").run()
    killed = SelfPlayLeague.create(config, tmp_path / "killed")
    killed.step()  # the process "dies" after round 1; its state is on disk
    return whole, SelfPlayLeague.load(tmp_path / "killed").run()
