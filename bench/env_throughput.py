"""Steps/s of each raw environment against the same game through marl's registry/adapter.

Both sides are driven by the same loop shape: read the acting agent's observation and legal
actions, pick a uniformly random legal action with numpy, step. For OpenSpiel the raw side
drives `pyspiel` directly (chance nodes sampled, the information-state / observation tensor
read at every decision, as an agent would need it). Runs alternate raw/ours and the medians
are compared (the machines are noisy).

    python bench/env_throughput.py [--seconds 2] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import games  # noqa: E402
from common import write_results  # noqa: E402


def raw_openspiel(name: str) -> Callable[[float, int], tuple[int, float]]:
    """Drive pyspiel directly for `seconds`; returns (player moves, elapsed)."""
    import pyspiel

    game = pyspiel.load_game(name)
    info_tensor = game.get_type().provides_information_state_tensor

    def run(seconds: float, seed: int) -> tuple[int, float]:
        rng = np.random.default_rng(seed)
        steps = 0
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            state = game.new_initial_state()
            while not state.is_terminal():
                if state.is_chance_node():
                    outcomes, probs = zip(*state.chance_outcomes())
                    state.apply_action(outcomes[rng.choice(len(outcomes), p=probs)])
                    continue
                player = state.current_player()
                _obs = np.asarray(
                    state.information_state_tensor(player) if info_tensor else state.observation_tensor(player),
                    dtype=np.float32,
                )
                mask = np.asarray(state.legal_actions_mask(player), dtype=np.int8)
                legal = np.flatnonzero(mask)
                state.apply_action(int(legal[rng.integers(len(legal))]))
                steps += 1
            state.returns()
        return steps, time.perf_counter() - start

    return run


def timed_episodes(make_env: Callable[[], Any], prepare: Callable[[Any], Callable[[np.random.Generator], int]]
                   ) -> Callable[[float, int], tuple[int, float]]:
    """Reset and play episodes of one env for `seconds`; returns (steps, elapsed).

    ``prepare(env)`` gives the function that plays one episode of the freshly reset env and
    returns its steps; episode k resets with ``seed + k``, every action draws from one
    generator seeded with `seed`.
    """

    def run(seconds: float, seed: int) -> tuple[int, float]:
        env = make_env()
        rng = np.random.default_rng(seed)
        play = prepare(env)
        steps = 0
        episode = 0
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            env.reset(seed=seed + episode)
            episode += 1
            steps += play(rng)
        return steps, time.perf_counter() - start

    return run


def aec_loop(make_env: Callable[[], Any]) -> Callable[[float, int], tuple[int, float]]:
    """Drive a PettingZoo AECEnv with uniform random legal actions."""

    def prepare(env: Any) -> Callable[[np.random.Generator], int]:
        def play(rng: np.random.Generator) -> int:
            steps = 0
            for _agent in env.agent_iter():
                observation, _reward, termination, truncation, _info = env.last()
                if termination or truncation:
                    env.step(None)
                    continue
                legal = np.flatnonzero(observation["action_mask"])
                env.step(int(legal[rng.integers(len(legal))]))
                steps += 1
            return steps

        return play

    return timed_episodes(make_env, prepare)


def parallel_loop(make_env: Callable[[], Any]) -> Callable[[float, int], tuple[int, float]]:
    """Drive a PettingZoo ParallelEnv with uniform random discrete actions; counts joint steps."""

    def prepare(env: Any) -> Callable[[np.random.Generator], int]:
        sizes = {a: env.action_space(a).n for a in env.possible_agents}

        def play(rng: np.random.Generator) -> int:
            steps = 0
            while env.agents:
                env.step({a: int(rng.integers(sizes[a])) for a in env.agents})
                steps += 1
            return steps

        return play

    return timed_episodes(make_env, prepare)


def cases() -> dict[str, tuple[Callable, Callable]]:
    """(raw, ours) drivers per game id."""
    from mpe2 import simple_spread_v3
    from pettingzoo.classic import connect_four_v3

    return {
        "openspiel/kuhn_poker": (raw_openspiel("kuhn_poker"), aec_loop(lambda: games.make("openspiel/kuhn_poker"))),
        "openspiel/connect_four": (
            raw_openspiel("connect_four"),
            aec_loop(lambda: games.make("openspiel/connect_four")),
        ),
        "mpe/simple_spread": (
            parallel_loop(lambda: simple_spread_v3.parallel_env()),
            parallel_loop(lambda: games.make("mpe/simple_spread")),
        ),
        "classic/connect_four": (
            aec_loop(lambda: connect_four_v3.env()),
            aec_loop(lambda: games.make("classic/connect_four")),
        ),
    }


def main() -> None:
    """Run every case, alternating raw and ours, and write bench/results/env_throughput.json."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    results: dict[str, Any] = {}
    seeds = list(range(args.repeats))
    for game_id, (raw, ours) in cases().items():
        raw_rates, our_rates = [], []
        for seed in seeds:
            steps, elapsed = raw(args.seconds, seed)
            raw_rates.append(steps / elapsed)
            steps, elapsed = ours(args.seconds, seed)
            our_rates.append(steps / elapsed)
        raw_median, our_median = statistics.median(raw_rates), statistics.median(our_rates)
        results[game_id] = {
            "raw_steps_per_s": raw_rates,
            "marl_steps_per_s": our_rates,
            "raw_median": raw_median,
            "marl_median": our_median,
            "marl_over_raw": our_median / raw_median,
            "overhead_pct": 100.0 * (1.0 - our_median / raw_median),
        }
        print(
            f"{game_id:26s} raw {raw_median:9.0f}/s  marl {our_median:9.0f}/s  "
            f"ratio {our_median / raw_median:.3f}",
            flush=True,
        )
    command = "python bench/env_throughput.py " + " ".join(sys.argv[1:])
    print(write_results("env_throughput", command.strip(), seeds, results))


if __name__ == "__main__":
    main()
