"""`marl eval`: equilibria, Stackelberg and Pareto, exploitability, alpha-rank, correlated equilibria, Elo, CFR, Markov.

Numpy, scipy, pygambit and pyspiel are imported inside the handlers, so `marl --help` stays fast.
Every problem with the input (files, payoffs, policies, methods that do not apply) is raised as
a `games.GameError`, which `marl.cli.main` prints as one line with exit code 2.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Callable

from games.io import read_json
from games.nash_methods import METHODS as NASH_METHODS
from marl.cli import eval_mdp, eval_pomdp
from marl.cli.args import (MAX_COUNT, add_command, add_command_group, bounded_int, finite_float, non_negative_float,
                           non_negative_int, output_file, positive_float, positive_int, seed_int)
from marl.cli.output import emit, table

CFR_METHODS = ("cfr", "cfr+", "mccfr", "sequence-form-lp")  # games.extensive.SOLVER_METHODS, without importing pyspiel
# Iterations of a learning dynamic or of CFR past which a run would not finish in a day.
MAX_ITERATIONS = 10**8
_iterations = bounded_int(1, MAX_ITERATIONS, "a number of iterations")


# --- argument types ----------------------------------------------------------------------------------


def _population_size(text: str) -> int:
    value = positive_int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"the population size must be at least 2, got {value}")
    return value


# Gambit's path-following and subdivision methods have no bound on their running time; the CLI
# stops one after this many seconds (`--time-limit`).
DEFAULT_TIME_LIMIT = 60.0


def _finite_float(text: str) -> float:
    return finite_float(text, 1e12)


def _confidence(text: str) -> float:
    value = finite_float(text)
    if not 0.5 < value < 1.0:
        raise argparse.ArgumentTypeError(f"expected a confidence level strictly between 0.5 and 1, got {text[:40]!r}")
    return value


def _prior_sd(text: str) -> float:
    value = positive_float(text)
    if not 1e-3 <= value <= 1e9:
        raise argparse.ArgumentTypeError(f"expected a prior sd in [0.001, 1e9] (Elo points), got {text[:40]!r}")
    return value


# --- registration -----------------------------------------------------------------------------------------


def _eval_command(
    eval_sub: Any,
    name: str,
    handler: Callable[[argparse.Namespace], int],
    file_flag: str | None = "--payoffs",
    file_help: str | None = None,
) -> argparse.ArgumentParser:
    """`add_command` with the texts of `_TEXT[name]`; with a `file_flag`, the game comes from --game ID or that file."""
    help, description = _TEXT[name]
    parser = add_command(eval_sub, name, help, description, handler)
    if file_flag is not None:
        group = parser.add_mutually_exclusive_group(required=True)
        group.add_argument("--game", metavar="ID", help="a registered game id (see `marl games list`)")
        group.add_argument(
            file_flag,
            metavar="FILE",
            help=file_help or "a payoff file: .json {\"payoffs\": ...}, .npy [N, A_0, ..] or .csv (see games.normal_form)",
        )
    return parser


# The help line and the description of each `marl eval` subcommand.
_TEXT: dict[str, tuple[str, str]] = {
    "nash": (
        "Nash equilibria of a normal-form game",
        "Nash equilibria of a normal-form game: LP (zero-sum), Gambit enumeration and path "
        "following, pure equilibria, or learning dynamics. "
        "Example: marl eval nash --game matrix/battle_of_sexes --method enumerate --json"
    ),
    "stackelberg": (
        "strong Stackelberg equilibrium of a two-player game",
        "The strong Stackelberg equilibrium of a two-player normal-form game: the leader (--leader) "
        "commits to the mixed strategy that is best for it once the follower best-responds, ties "
        "broken in the leader's favour; one LP per follower action (Conitzer & Sandholm 2006). "
        "Beside it, the best pure commitment and the leader's payoffs at the Nash equilibria. "
        "Example: marl eval stackelberg --game matrix/battle_of_sexes --leader 1 --json"
    ),
    "exploitability": (
        "NashConv and exploitability of a policy",
        "NashConv (sum of best-response gains) and exploitability (NashConv / players) of a "
        "policy. For normal-form games the policy file is {\"profile\": [[p0 probabilities], [p1 ...]]}; "
        "for OpenSpiel games it is a tabular policy file (as written by `marl eval solve`) or a `marl train` "
        "run. With --approximate (OpenSpiel games too large for exact best responses) each player's best "
        "response is learned instead and the numbers are one-sided LOWER BOUNDS (league.approx_exploitability). "
        "Example: marl eval exploitability --game openspiel/kuhn_poker --policy uniform --json"
    ),
    "alpharank": (
        "alpha-rank of a normal-form game",
        "Alpha-rank (Omidshafiei et al. 2019): the stationary distribution of a finite-population "
        "Moran process over pure profiles, with its attractor classes. One population per player, or one "
        "population with --symmetric (or a payoff file holding one matrix). "
        "Example: marl eval alpharank --game matrix/battle_of_sexes --alpha 100 --json"
    ),
    "correlated": (
        "welfare-maximising (coarse) correlated equilibrium",
        "The correlated (or coarse correlated, --coarse) equilibrium of maximum social welfare, "
        "by linear programming. Example: marl eval correlated --game matrix/chicken --json"
    ),
    "elo": (
        "Elo ratings from a results matrix",
        "Elo ratings (Bradley-Terry on the Elo scale, mean 0) with standard deviations, from a JSON "
        "file {\"wins\": [[...]], \"draws\": [[...]], \"names\": [...]} where wins[i][j] counts wins of i over j "
        "(draws and names are optional). Example: marl eval elo --results results.json --json"
    ),
    "solve": (
        "CFR / CFR+ / MCCFR on an OpenSpiel game",
        "Run OpenSpiel's CFR, CFR+ or external-sampling MCCFR and write the average policy to a "
        "file (usable with `marl eval exploitability --policy FILE`). "
        "Example: marl eval solve --game openspiel/kuhn_poker --method cfr+ --iterations 100 --out kuhn.json"
    ),
    "markov": (
        "Shapley value iteration on a zero-sum Markov game",
        "Values and maximin policies of a two-player zero-sum Markov game by Shapley's value "
        "iteration. Example: marl eval markov --game markov/soccer --epsilon 1e-8 --json"
    ),
}


def register(sub: Any) -> None:
    """Add `marl eval nash|stackelberg|exploitability|alpharank|correlated|elo|solve|markov|mdp|pomdp` (eval_mdp, eval_pomdp)."""
    eval_sub = add_command_group(
        sub,
        "eval",
        "equilibria, exploitability, alpha-rank, ratings",
        "Game-theoretic evaluation. Example: marl eval nash --game matrix/battle_of_sexes --all",
    )

    p = _eval_command(eval_sub, "nash", _nash)
    p.add_argument("--method", choices=NASH_METHODS, default="auto", help="solver (default auto)")
    p.add_argument("--all", action="store_true", help="list every equilibrium the method can find")
    p.add_argument("--iterations", type=_iterations, default=None, help="iterations of the learning dynamics")
    p.add_argument("--time-limit", type=positive_float, default=DEFAULT_TIME_LIMIT, metavar="SECONDS",
                   help=f"stop a Gambit method that runs longer than this (default {DEFAULT_TIME_LIMIT:g})")

    p = _eval_command(eval_sub, "stackelberg", _stackelberg)
    p.add_argument("--leader", type=int, choices=(0, 1), default=0, help="the player who commits first (default 0)")

    p = _eval_command(eval_sub, "exploitability", _exploitability)
    p.add_argument("--policy", required=True, metavar="uniform|FILE",
                   help="'uniform', a policy file, or (OpenSpiel games) a `marl train` run directory or checkpoint")
    group = p.add_argument_group("approximate", "best responses without the exact tree walk; every number is a lower bound")
    group.add_argument("--approximate", action="store_true",
                       help="find each player's best response approximately (OpenSpiel turn-based games); report lower bounds")
    for flag, kind, metavar, text in _APPROXIMATE_OPTIONS:
        group.add_argument(flag, type=kind, default=None, metavar=metavar, help=text)
    group.add_argument("--profile-values", choices=("auto", "exact", "sampled"), default=None,
                       help="the policy's own values: exact (a walk of the tree), sampled (fresh episodes paired with "
                            "the responses'), auto (exact for tables, sampled for a trained run; default)")

    p = _eval_command(eval_sub, "alpharank", _alpharank)
    p.add_argument("--alpha", type=non_negative_float, default=100.0, help="selection intensity (default 100)")
    p.add_argument("--population-size", type=_population_size, default=50, help="population size m (default 50)")
    p.add_argument(
        "--local", action="store_true", help="local selection model (single population: payoff against the resident only)"
    )
    p.add_argument("--symmetric", action="store_true", help="one population (the game must be symmetric)")

    p = _eval_command(eval_sub, "correlated", _correlated)
    p.add_argument("--coarse", action="store_true", help="coarse correlated equilibrium (CCE) instead of CE")

    p = _eval_command(eval_sub, "elo", _elo, file_flag=None)
    p.add_argument("--results", required=True, metavar="FILE", help="the results file (JSON)")
    p.add_argument("--prior-sd", type=_prior_sd, default=1000.0, help="sd of the Gaussian prior (default 1000)")
    p.add_argument("--offset", type=_finite_float, default=0.0, help="mean rating to report (default 0; 1500 for chess)")

    p = _eval_command(eval_sub, "solve", _solve, file_flag=None)
    p.add_argument("--game", required=True, metavar="ID", help="an OpenSpiel game id (openspiel/...)")
    p.add_argument("--method", choices=CFR_METHODS, default="cfr+", help="solver (default cfr+)")
    p.add_argument("--iterations", type=_iterations, default=100, help="iterations (default 100; not used by sequence-form-lp)")
    p.add_argument("--out", required=True, type=output_file, metavar="FILE", help="where to write the average policy")
    p.add_argument("--seed", type=seed_int, default=0, help="random seed (MCCFR; default 0)")

    p = _eval_command(eval_sub, "markov", _markov, file_flag="--file",
                      file_help="a Markov game JSON file (see games.markov_model)")
    p.add_argument("--epsilon", type=positive_float, default=1e-8, help="value accuracy (default 1e-8)")
    eval_mdp.register(eval_sub)
    eval_pomdp.register(eval_sub)


# The options of --approximate (each refused without it): flag, type, metavar, help. Defaults are
# those of league.approx_exploitability.ApproximateConfig.
_APPROXIMATE_OPTIONS = (
    ("--response", str, "learned|sampled_tree", "learned responses, or exact ones of sampled chance trees (default learned)"),
    ("--deals", positive_int, "D", "deals of each sampled chance tree: sampled_tree and walks (default 1000000)"),
    ("--evaluation", str, "episodes|walks", "measure by episodes, or by walks of sampled chance trees (default episodes)"),
    ("--learner", str, "NAME", "the discrete learner of each response (marl.learners.registry; default dqn)"),
    ("--learner-config", str, "YAML", "its config overrides as a YAML mapping, e.g. '{learning_rate: 0.001, gamma: 1.0}' "
     "(replaces the defaults of league.approx_exploitability.learner_overrides)"),
    ("--seeds", positive_int, "K", "learners per player; the best on its selection episodes is kept (default 3)"),
    ("--steps", positive_int, "N", "each learner's own decisions of training (default 50000)"),
    ("--selection-episodes", non_negative_int, "N", "episodes per learner to choose the best (default 2000)"),
    ("--eval-episodes", bounded_int(2, MAX_COUNT, "a number of episodes >= 2"), "N",
     "fresh episodes that measure the kept learner (default 20000)"),
    ("--confidence", _confidence, "C", "level of each one-sided bound (default 0.95)"),
    ("--seed", seed_int, "S", "random seed of the training and the episodes (default 0)"),
)


# --- game resolution ----------------------------------------------------------------------------------------


def _normal_form_game(args: argparse.Namespace, purpose: str) -> Any:
    """The NormalFormGame named by --game (a normal-form or OpenSpiel matrix game) or read from --payoffs."""
    import games
    from games.errors import SolverError
    from games.normal_form import NormalFormGame, load_payoffs

    if args.payoffs is not None:
        return load_payoffs(args.payoffs)
    spec = games.spec(args.game)
    if spec.exact_model == "normal-form":
        return games.model(args.game)
    if spec.exact_model == "openspiel":
        import pyspiel

        game = games.model(args.game)
        if isinstance(game, (pyspiel.MatrixGame, pyspiel.TensorGame)):
            from open_spiel.python.egt.utils import game_payoffs_array

            payoffs = game_payoffs_array(game)
            if isinstance(game, pyspiel.MatrixGame):
                rows, cols = payoffs.shape[1:]
                actions = [[game.row_action_name(a) for a in range(rows)], [game.col_action_name(a) for a in range(cols)]]
            else:
                actions = [[game.action_name(p, a) for a in range(n)] for p, n in enumerate(payoffs.shape[1:])]
            try:
                return NormalFormGame(payoffs, actions=actions, name=spec.id)
            except games.GameError:
                return NormalFormGame(payoffs, name=spec.id)  # repeated or empty action names
        raise SolverError(
            f"{purpose} needs a normal-form game; {spec.id} is an extensive-form OpenSpiel game "
            "(use `marl eval exploitability` or `marl eval solve`)"
        )
    if spec.exact_model == "markov":
        raise SolverError(f"{purpose} needs a normal-form game; {spec.id} is a Markov game (use `marl eval markov`)")
    raise SolverError(f"{purpose} needs a normal-form game; {spec.id} has no exact model")


def _single_matrix_file(path: str) -> bool:
    """True when a payoff file holds one matrix (a .json 2-D "payoffs" or a .csv with one number per cell)."""
    from games.errors import GameError, PayoffError
    from games.io import read_text

    suffix = Path(path).suffix.lower()
    if suffix == ".json":
        try:
            document = read_json(path, PayoffError)
        except GameError:
            return False
        payoffs = document.get("payoffs") if isinstance(document, dict) else None
        depth = 0
        while isinstance(payoffs, list) and payoffs:
            depth += 1
            payoffs = payoffs[0]
        return depth == 2
    if suffix == ".csv":
        try:
            text = read_text(path, PayoffError)
        except GameError:
            return False
        for line in text.splitlines():
            cells = line.split(",")
            if not line.strip() or cells[0].lstrip().startswith("#"):
                continue
            return len(cells[0].split()) == 1
    return False


def _game_name(args: argparse.Namespace, game: Any) -> str:
    return args.game if getattr(args, "game", None) else (getattr(game, "name", None) or str(args.payoffs))


def _format_strategy(names: list[str], probabilities: Any) -> str:
    shown = [f"{n} {p:.6g}" for n, p in zip(names, probabilities) if p > 1e-12]
    return ", ".join(shown) if shown else "(none)"


# --- handlers ---------------------------------------------------------------------------------------------------


def _nash(args: argparse.Namespace) -> int:
    from games.nash import solve_nash
    from games.solution_concepts import pareto_report

    game = _normal_form_game(args, "nash")
    result = solve_nash(game, method=args.method, all_equilibria=args.all, iterations=args.iterations,
                        time_limit=args.time_limit)
    document = result.to_dict()
    rows = []
    for k, equilibrium in enumerate(result.equilibria, start=1):
        for p, (strategy, payoff) in enumerate(zip(equilibrium.strategies, equilibrium.payoffs)):
            rows.append((k if p == 0 else "", game.players[p], _format_strategy(game.actions[p], strategy), float(payoff)))
    count = len(result.equilibria)
    header = (
        f"{_game_name(args, game)}: {result.method}, {count} equilibri{'um' if count == 1 else 'a'}"
        f"{' (complete)' if result.complete else ''}"
    )
    pareto = pareto_report(game, [e.payoffs for e in result.equilibria])
    document["pareto"] = pareto.to_dict()
    lines = [header, result.note, "", table(["#", "player", "strategy", "payoff"], rows), "", _pareto_line(pareto)]
    emit(document, "\n".join(lines), args.json)
    return 0


def _pareto_line(pareto: Any) -> str:
    """One line: which equilibria are Pareto efficient, and how many pure profiles are Pareto optimal."""
    def yes(flag: bool) -> str:
        return "yes" if flag else "no"

    verdicts = ", ".join(
        f"#{k} {yes(v.efficient_among_pure)}/{yes(v.efficient_among_mixed)}" for k, v in enumerate(pareto.verdicts, 1)
    )
    cells = int(pareto.game.payoffs[0].size)
    return (
        f"Pareto efficient (among pure / mixed outcomes): {verdicts or 'no equilibria'}; "
        f"{len(pareto.optimal_profiles)} of {cells} pure profiles are Pareto optimal (--json lists them)"
    )


def _stackelberg(args: argparse.Namespace) -> int:
    from games.solution_concepts import stackelberg

    game = _normal_form_game(args, "stackelberg")
    result = stackelberg(game, leader=args.leader)
    leader_actions, follower_actions = game.actions[result.leader], game.actions[result.follower]
    responses = ", ".join(follower_actions[j] for j in result.follower_best_responses)
    if result.nash_leader_payoffs:
        nash = ", ".join(f"{v:.6g}" for v in sorted(set(round(v, 12) for v in result.nash_leader_payoffs)))
        nash_line = f"leader's payoff at the Nash equilibria ({result.nash_method}): {nash}; commitment gains " \
                    f"{result.commitment_gain:.6g}"
    else:
        nash_line = f"no Nash equilibrium to compare with (method {result.nash_method})"
    rows = [(follower_actions[j], "never a best response" if v is None else float(v))
            for j, v in enumerate(result.response_values)]
    text = "\n".join(
        [
            f"{_game_name(args, game)}: strong Stackelberg equilibrium, leader {game.players[result.leader]}, "
            f"follower {game.players[result.follower]}",
            f"leader commits to: {_format_strategy(leader_actions, result.commitment)}",
            f"follower responds: {follower_actions[result.response]} (best responses: {responses})",
            f"payoffs: leader {result.leader_payoff:.6g}, follower {result.follower_payoff:.6g}",
            f"best pure commitment: {leader_actions[result.pure_commitment]}, answered by "
            f"{follower_actions[result.pure_response]}: leader {result.pure_leader_payoff:.6g}",
            nash_line,
            "",
            table(["follower action", "leader's best payoff when it is the reply (LP)"], rows),
        ]
    )
    emit(result.to_dict(), text, args.json)
    return 0


def _is_checkpoint(path: str) -> bool:
    """A `marl train` run directory or checkpoint file (as opposed to a tabular policy JSON)."""
    candidate = Path(path)
    return candidate.is_dir() or candidate.suffix == ".pt"


def _checkpoint_exploitability(game: Any, path: str) -> Any:
    """Exact exploitability of the greedy policies of a `marl train` checkpoint on an OpenSpiel game."""
    import games
    from games.errors import PolicyError
    from games.extensive import exploitability
    from marl.train import load_policies

    run = load_policies(path)
    trained_on = games.model(run.game_id, **run.game_options) if games.spec(run.game_id).exact_model == "openspiel" else None
    if trained_on is None or str(trained_on) != str(game):
        raise PolicyError(f"checkpoint {path} was trained on {run.game_id}, not on {game}")
    return exploitability(game, run.policies)


def _read_profile(path: str, expected: str) -> Any:
    """The "profile" of a policy file {"profile": ...}; `expected` says what it must hold, for the error."""
    from games.errors import PolicyError

    document = read_json(path, PolicyError, "policy file")
    if not isinstance(document, dict) or "profile" not in document:
        raise PolicyError(f"policy file {path}: expected a JSON object {{\"profile\": ...}} with {expected}")
    return document["profile"]


def _approximate_settings(args: argparse.Namespace) -> dict[str, Any] | None:
    """The --approximate options given, as ApproximateConfig overrides (None without --approximate); one line if misused."""
    from marl.errors import ConfigError

    given = {flag: getattr(args, flag[2:].replace("-", "_")) for flag, *_ in _APPROXIMATE_OPTIONS}
    given["--profile-values"] = args.profile_values
    given = {flag: value for flag, value in given.items() if value is not None}
    if not args.approximate:
        if given:
            raise ConfigError(f"{next(iter(given))} needs --approximate (it sets how the best responses are learned)")
        return None
    settings = {flag[2:].replace("-", "_"): value for flag, value in given.items() if flag != "--seed"}
    if "learner_config" in settings:
        from marl.schema import load_yaml_text

        settings["learner_config"] = load_yaml_text(settings["learner_config"], "--learner-config")
    return settings


def _exploitability(args: argparse.Namespace) -> int:
    import games
    from games.errors import PolicyError, SolverError

    approximate = _approximate_settings(args)
    if approximate is not None:
        return _approximate_exploitability(args, approximate)
    model_kind = "normal-form"
    if args.game is not None:
        spec = games.spec(args.game)
        model_kind = spec.exact_model
        if model_kind == "openspiel":
            game = games.model(args.game)
            if args.policy != "uniform" and _is_checkpoint(args.policy):
                result = _checkpoint_exploitability(game, args.policy)
            else:
                from games.extensive import exploitability_from_file

                result = exploitability_from_file(game, None if args.policy == "uniform" else args.policy)
            _print_exploitability(args, spec.id, result, None)
            return 0
        if model_kind == "markov":
            from games.markov_solvers import markov_nash_conv, uniform_profile

            markov = games.model(args.game)
            if args.policy == "uniform":
                markov_profile: Any = uniform_profile(markov)
            else:
                markov_profile = _read_profile(
                    args.policy,
                    f"one [states x actions] array per player ({markov.num_states} states, "
                    f"{list(markov.num_actions)} actions)",
                )
            result = markov_nash_conv(markov, markov_profile)
            _print_exploitability(args, spec.id, result, list(markov.players))
            return 0
        if model_kind != "normal-form":
            raise SolverError(f"game {spec.id} has no exact model, so its exploitability cannot be computed exactly")
    from games.nash import nash_conv

    game = _normal_form_game(args, "exploitability")
    if args.policy == "uniform":
        profile: Any = [[1.0 / n] * n for n in game.num_actions]
    else:
        profile = _read_profile(
            args.policy,
            f"one probability vector per player ({game.num_players} players, {list(game.num_actions)} actions)",
        )
    try:
        result = nash_conv(game, profile)
    except PolicyError as error:
        where = "the uniform policy" if args.policy == "uniform" else f"policy file {args.policy}"
        raise PolicyError(f"{where} does not fit game {_game_name(args, game)}: {error}") from None
    _print_exploitability(args, _game_name(args, game), result, game.players)
    return 0


def _approximate_exploitability(args: argparse.Namespace, settings: dict[str, Any]) -> int:
    """`marl eval exploitability --approximate`: lower bounds from learned best responses (league.approx_exploitability)."""
    import sys

    import games
    from games.errors import SolverError
    from league.approx_exploitability import (LABEL, ApproximateConfig, approximate_exploitability,
                                              check_approximate_config, check_turn_based, load_profile)
    from marl.schema import from_dict

    if args.game is None or games.spec(args.game).exact_model != "openspiel":
        what = f"--payoffs {args.payoffs}" if args.game is None else f"{games.spec(args.game).id}, which is not one"
        raise SolverError(f"--approximate learns best responses in OpenSpiel games; got {what} "
                          "(drop --approximate: normal-form and Markov games have exact best responses)")
    config = from_dict(ApproximateConfig, settings, "approximate")
    check_approximate_config(config, "approximate")
    game = games.model(args.game)
    check_turn_based(game)
    players, values, kind = load_profile(game, args.policy, config.profile_values)

    def progress(gain: Any) -> None:
        sys.stderr.write(f"player_{gain.seat}: gain {LABEL} {gain.gain_lower_bound:.6g} "
                         f"(estimate {gain.gain_estimate:.6g}, seed {gain.selected} kept)\n")

    result = approximate_exploitability(game, players, config, 0 if args.seed is None else args.seed, values, progress)
    document = {"game": games.spec(args.game).id, "policy": args.policy, "policy_kind": kind,
                "seed": 0 if args.seed is None else args.seed, **result.to_dict()}
    rows = [(f"player_{s.seat}", s.profile_value, s.profile_values, s.response_value, s.gain_estimate, s.gain_stderr,
             s.gain_lower_bound, s.selected) for s in result.seats]
    headers = ["player", "value", "value from", "response value", "gain estimate", "stderr", f"gain {LABEL}",
               "seed kept"]
    text = "\n".join([f"{document['game']}: policy {args.policy}", f"approximate: {result.describe()}",
                      f"NashConv {LABEL} {result.nash_conv_lower_bound:.6g} (estimate {result.nash_conv_estimate:.6g}, "
                      f"stderr {result.nash_conv_stderr:.3g}), exploitability {LABEL} "
                      f"{result.exploitability_lower_bound:.6g} (estimate {result.exploitability_estimate:.6g})",
                      "", table(headers, rows)])
    emit(document, text, args.json)
    return 0


def _print_exploitability(args: argparse.Namespace, name: str, result: Any, players: list[str] | None) -> None:
    document = result.to_dict()
    rows = [
        (players[p] if players else f"player_{p}", float(v), float(b), float(b - v))
        for p, (v, b) in enumerate(zip(result.values, result.best_response_values))
    ]
    text = "\n".join(
        [
            f"{name}: policy {args.policy}",
            f"NashConv {result.nash_conv:.6g}, exploitability {result.exploitability:.6g}",
            "",
            table(["player", "value", "best-response value", "gain"], rows),
        ]
    )
    emit(document, text, args.json)


# A large meta-game's ranking is cut in the text output: the top profiles and classes, their
# highest-mass members, and what the rest holds (`--json` has everything).
_SHOWN_PROFILES = 30
_SHOWN_CLASS_MEMBERS = 10


def _alpharank(args: argparse.Namespace) -> int:
    from games.alpharank import alpharank

    game = _normal_form_game(args, "alpha-rank")
    if args.payoffs is not None and _single_matrix_file(args.payoffs):
        # One matrix M: the symmetric game M[i, j] = payoff of i against j, one population.
        result = alpharank(
            [game.payoffs[0]],
            alpha=args.alpha,
            population_size=args.population_size,
            local=args.local,
            action_names=[game.actions[0]],
        )
    else:
        result = alpharank(
            game, alpha=args.alpha, population_size=args.population_size, local=args.local, symmetric=args.symmetric
        )
    document = result.to_dict()
    ranking = result.ranking()
    rows = [(" ".join(labels) if len(labels) > 1 else labels[0], mass) for labels, mass in ranking[:_SHOWN_PROFILES]]
    if len(ranking) > _SHOWN_PROFILES:
        rest = ranking[_SHOWN_PROFILES:]
        rows.append((f"... {len(rest)} more profiles (--json lists all)", float(sum(mass for _, mass in rest))))
    class_lines = []
    for k, c in enumerate(result.classes[:_SHOWN_PROFILES], start=1):
        top = sorted(range(len(c.pi)), key=lambda i: (-c.pi[i], i))
        members = ", ".join(f"({','.join(c.labels[i])}) {c.pi[i]:.4g}" for i in top[:_SHOWN_CLASS_MEMBERS])
        more = f", ... {len(top) - _SHOWN_CLASS_MEMBERS} more" if len(top) > _SHOWN_CLASS_MEMBERS else ""
        class_lines.append(f"  class {k}: mass {c.mass:.6g}: {members}{more}")
    if len(result.classes) > _SHOWN_PROFILES:
        class_lines.append(f"  ... {len(result.classes) - _SHOWN_PROFILES} more classes (--json lists all)")
    populations = "one population" if result.single_population else "one population per player"
    text = "\n".join(
        [
            f"{_game_name(args, game)}: alpha-rank, alpha {result.alpha:g}, population size "
            f"{result.population_size}, {populations}{', local selection' if result.local else ''}",
            "",
            table(["profile", "mass"], rows),
            "",
            f"{len(result.classes)} attractor class(es) (sink components of the response graph):",
            *class_lines,
        ]
    )
    emit(document, text, args.json)
    return 0


def _correlated(args: argparse.Namespace) -> int:
    import numpy as np

    from games.nash import correlated_equilibrium

    game = _normal_form_game(args, "correlated equilibrium")
    joint, payoffs = correlated_equilibrium(game, coarse=args.coarse)
    support = [
        {"actions": [game.actions[p][a] for p, a in enumerate(index)], "probability": float(joint[index])}
        for index in np.ndindex(*joint.shape)
        if joint[index] > 1e-12
    ]
    document = {
        "coarse": bool(args.coarse),
        "joint": joint.tolist(),
        "payoffs": [float(v) for v in payoffs],
        "welfare": float(np.sum(payoffs)),
        "support": support,
    }
    concept = "coarse correlated equilibrium" if args.coarse else "correlated equilibrium"
    rows = [(", ".join(s["actions"]), s["probability"]) for s in support]
    text = "\n".join(
        [
            f"{_game_name(args, game)}: welfare-maximising {concept}, welfare {float(np.sum(payoffs)):.6g}",
            "payoffs: " + ", ".join(f"{game.players[p]} {float(v):.6g}" for p, v in enumerate(payoffs)),
            "",
            table(["joint action", "probability"], rows),
        ]
    )
    emit(document, text, args.json)
    return 0


def _elo(args: argparse.Namespace) -> int:
    from games.errors import PayoffError
    from games.ratings import fit_elo

    data = read_json(args.results, PayoffError, "results file")
    if not isinstance(data, dict) or "wins" not in data:
        raise PayoffError(f"results file {args.results}: expected a JSON object with a 'wins' matrix")
    unknown = sorted(set(data) - {"wins", "draws", "names"})
    if unknown:
        raise PayoffError(f"results file {args.results}: unknown key {unknown[0]!r} (valid keys: wins, draws, names)")
    names = data.get("names")
    if names is not None and (not isinstance(names, list) or not all(isinstance(n, str) for n in names)):
        raise PayoffError(f"results file {args.results}: 'names' must be a list of strings")
    try:
        fit = fit_elo(data["wins"], data.get("draws"), names, prior_sd=args.prior_sd, offset=args.offset)
    except PayoffError as error:
        raise PayoffError(f"results file {args.results}: {error}") from None
    document = fit.to_dict()
    order = sorted(range(len(fit.names)), key=lambda i: -fit.ratings[i])
    rows = [(fit.names[i], float(fit.ratings[i]), float(fit.stddev[i]), document["games"][i]) for i in order]
    text = "\n".join(
        [
            f"Elo ratings (Bradley-Terry, mean {args.offset:g}) from {args.results}",
            "",
            table(["player", "rating", "stddev", "games"], rows),
        ]
    )
    emit(document, text, args.json)
    return 0


def _solve(args: argparse.Namespace) -> int:
    import games
    from games.errors import SolverError

    spec = games.spec(args.game)
    if spec.exact_model != "openspiel":
        raise SolverError(f"`marl eval solve` runs CFR and the sequence-form LP on OpenSpiel games; {spec.id} is not one "
                          "(try `marl eval nash`)")
    from games.extensive import solve_to_file

    summary = solve_to_file(games.model(args.game), args.method, args.iterations, args.out, args.seed)
    lines = [f"{k}: {_format_value(v)}" for k, v in summary.items()]
    emit(summary, "\n".join(lines), args.json)
    return 0


def _format_value(value: Any) -> str:
    """A summary value for the text output: floats to 6 significant digits, lists of them likewise."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_format_value(v) for v in value) + "]"
    return str(value)


def _markov(args: argparse.Namespace) -> int:
    import games
    from games.errors import SolverError

    if args.file is not None:
        from games.markov import MarkovGame

        game = MarkovGame.from_json(args.file)
    else:
        spec = games.spec(args.game)
        if spec.exact_model != "markov":
            raise SolverError(f"`marl eval markov` needs a Markov game; {spec.id} is not one (see `marl games list`)")
        game = games.model(args.game)
    from games.markov_solvers import solve_markov_cli

    document, text = solve_markov_cli(game, args.epsilon)
    emit(document, text, args.json)
    return 0
