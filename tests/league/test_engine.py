"""The one league interface (league.engine): declared kinds, config kinds, manifests, and the engines behind them."""

from __future__ import annotations

import json

import pytest

from league.config import Config
from league.engine import KINDS, LeagueEngine, config_from_data, config_kind, engine_class, kind_info, open_league
from league.errors import LeagueConfigError, LeagueStateError
from league.loop import League
from league.manifest import LEGACY_STATES, MANIFEST_FILE, read_manifest, write_manifest
from league.selfplay import SelfPlayLeague


def test_each_kind_names_its_engine_and_the_engine_declares_it():
    assert engine_class("psro") is League and engine_class("selfplay") is SelfPlayLeague
    assert set(KINDS) == set(LEGACY_STATES)  # every kind's pre-manifest directories are recognised
    for name in KINDS:
        engine = engine_class(name)
        assert engine.kind == name and isinstance(engine.format_version, int)
        for method in ("create", "load", "step", "run", "summary", "report"):
            assert callable(getattr(engine, method)), (name, method)
    with pytest.raises(LeagueConfigError, match=r"kind: unknown league kind 'chess' \(choose from psro, selfplay\)"):
        kind_info("chess")


def test_a_config_declares_its_kind_by_key_or_by_its_root_section():
    assert config_kind({"league": {"game": "matrix/rps"}}) == "psro"
    assert config_kind({"selfplay": {"game": "openspiel/tic_tac_toe"}}) == "selfplay"
    assert config_kind({"prd": {"iterations": 3}}) == "psro"  # every psro section is optional
    assert config_kind({"kind": "selfplay", "selfplay": {}}) == "selfplay"
    with pytest.raises(LeagueConfigError, match="both a league: and a selfplay: section"):
        config_kind({"league": {}, "selfplay": {}})
    with pytest.raises(LeagueConfigError, match="expected a mapping of sections"):
        config_kind([1, 2], "x.yaml")
    # The kind key is the file's, not the config's: the loader never sees it.
    config = config_from_data("psro", {"kind": "psro", "league": {"game": "matrix/rps", "generations": 2}})
    assert isinstance(config, Config) and config.league.generations == 2


def test_a_psro_league_is_a_league_engine_and_reopens_by_its_manifest(tmp_path):
    out = tmp_path / "rps"
    league = League.create(config_from_data("psro", {"league": {"game": "matrix/rps", "generations": 2}}), out)
    assert isinstance(league, LeagueEngine)
    league.run()
    assert read_manifest(out) == {"kind": "psro", "format_version": 1}
    again = open_league(out)
    assert type(again) is League and again.summary() == {**league.summary(), "wall_time": again.summary()["wall_time"]}
    assert again.history == league.history


def test_manifests_and_directories_without_one(tmp_path):
    with pytest.raises(LeagueStateError, match="is not a league directory"):
        read_manifest(tmp_path / "absent")
    with pytest.raises(LeagueStateError, match=r"is not a league directory \(none of league.json, state.json, league.pt\)"):
        read_manifest(tmp_path)
    # Written before manifests existed: the state file names the kind, format version 1.
    (tmp_path / "league.pt").write_bytes(b"")
    assert read_manifest(tmp_path) == {"kind": "selfplay", "format_version": 1}
    write_manifest(tmp_path, "psro", 3)
    assert json.loads((tmp_path / MANIFEST_FILE).read_text()) == {"kind": "psro", "format_version": 3}
    assert read_manifest(tmp_path) == {"kind": "psro", "format_version": 3}
    (tmp_path / MANIFEST_FILE).write_text("{not json")
    with pytest.raises(LeagueStateError, match="unreadable league manifest"):
        read_manifest(tmp_path)
    (tmp_path / MANIFEST_FILE).write_text("[" * 100_000)  # a reader without a depth bound recurses out
    with pytest.raises(LeagueStateError, match="unreadable league manifest: .*nested more than"):
        read_manifest(tmp_path)
