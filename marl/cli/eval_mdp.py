"""`marl eval mdp`: optimal values and policy of a finite MDP by dynamic programming (games.mdp_solvers).

The MDP is a one-player Markov game: a registered game with an exact Markov model (``gym/FrozenLake-v1``,
``gym/CliffWalking-v1``, ``gym/Taxi-v3``, ``gym/Blackjack-v1``) or a Markov game JSON file with one
player (`games.markov_model`). The text output is a summary: grid tasks are drawn on their map,
Blackjack as the two tables of Sutton & Barto's Figure 5.2, small MDPs state by state, large
ones as counts; ``--json`` has every array. numpy is imported inside the handler, so the parser
stays light. Bad input raises a `games.GameError`: one line, exit code 2.
"""

from __future__ import annotations

import argparse
from typing import Any

from marl.cli.args import add_command, finite_float, positive_float, positive_int
from marl.cli.output import emit, table

# games.mdp_solvers.METHODS, without importing numpy when the parser is built.
METHODS = ("value-iteration", "policy-iteration", "modified-policy-iteration", "policy-evaluation")
# MDPs with at most this many states are listed state by state in the text output.
_LISTED_STATES = 60
_ARROWS = {"left": "←", "west": "←", "right": "→", "east": "→", "up": "↑", "north": "↑", "down": "↓", "south": "↓"}


def _gamma(text: str) -> float:
    value = finite_float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a discount in [0, 1], got {text[:40]!r}")
    return value


def register(eval_sub: Any) -> None:
    """Add `marl eval mdp` to the `marl eval` subcommands."""
    parser = add_command(
        eval_sub,
        "mdp",
        "optimal values and policy of a one-player MDP (dynamic programming)",
        "Values and policy of a finite MDP by value iteration, policy iteration, modified policy iteration "
        "(k evaluation sweeps per improvement), or iterative policy evaluation of a given policy "
        "(games.mdp_solvers). Example: marl eval mdp --game gym/FrozenLake-v1?map_name=8x8 --gamma 0.99",
        _mdp,
    )
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--game", metavar="ID", help="a registered one-player game with an exact Markov model")
    group.add_argument("--file", metavar="FILE", help="a Markov game JSON file with one player (see games.markov_model)")
    parser.add_argument("--method", choices=METHODS, default="value-iteration",
                        help="the method (default value-iteration)")
    parser.add_argument("--gamma", type=_gamma, default=None, help="discount in [0, 1] (default: the model's own)")
    parser.add_argument("--theta", type=positive_float, default=1e-10,
                        help="stop when a sweep changes no value by theta or more (modified-policy-iteration: when the "
                             "Bellman residual is below theta; policy-iteration evaluates exactly) (default 1e-10)")
    parser.add_argument("--k", type=positive_int, default=5,
                        help="evaluation sweeps per improvement of modified-policy-iteration (default 5)")
    parser.add_argument("--soft", action="store_true",
                        help="maximum-entropy DP at --temperature: soft value iteration, soft policy iteration or soft "
                             "policy evaluation (the Boltzmann policy of the soft Q)")
    parser.add_argument("--temperature", type=positive_float, default=None,
                        help="the entropy weight alpha of --soft (default 1)")
    parser.add_argument("--policy", metavar="FILE", default=None,
                        help="policy-evaluation: a JSON {\"policy\": [S][A] probabilities}, such as this command's "
                             "--json output (default: uniform over the legal actions)")


def _load_game(args: argparse.Namespace) -> tuple[Any, str]:
    import games
    from games.errors import SolverError
    from games.markov_model import MarkovGame

    if args.file is not None:
        game = MarkovGame.from_json(args.file)
        label = game.name or args.file
    else:
        spec = games.spec(args.game)
        if spec.exact_model != "markov":
            raise SolverError(f"`marl eval mdp` needs a game with an exact Markov model; {spec.id} has "
                              f"{'none' if spec.exact_model == 'none' else 'a ' + spec.exact_model + ' model'}")
        game = games.model(args.game)
        label = args.game
    if game.num_players != 1:
        raise SolverError(f"{label} has {game.num_players} players; `marl eval mdp` solves one-player games "
                          "(`marl eval markov` solves two-player zero-sum ones)")
    if args.gamma is not None:
        from games.mdp import with_gamma

        game = with_gamma(game, args.gamma)
    return game, label


def _read_policy(path: str) -> Any:
    from games.errors import PolicyError
    from games.io import read_json

    document = read_json(path, PolicyError, "policy file")
    if not isinstance(document, dict) or "policy" not in document:
        raise PolicyError(f"policy file {path}: expected a JSON object {{\"policy\": [S][A] probabilities}}")
    return document["policy"]


def _mdp(args: argparse.Namespace) -> int:
    from games.errors import SolverError
    from games.mdp_solvers import solve_mdp

    if args.policy is not None and args.method != "policy-evaluation":
        raise SolverError(f"--policy is the policy that policy-evaluation evaluates; --method {args.method} finds "
                          "the optimal policy itself")
    if args.temperature is not None and not args.soft:
        raise SolverError("--temperature is the entropy weight of --soft; add --soft")
    temperature = (1.0 if args.temperature is None else args.temperature) if args.soft else None
    game, label = _load_game(args)
    policy = _read_policy(args.policy) if args.policy is not None else None
    if policy is not None:
        from games.errors import PolicyError

        try:
            solution = solve_mdp(game, args.method, theta=args.theta, k=args.k, policy=policy, temperature=temperature)
        except PolicyError as error:
            raise PolicyError(f"policy file {args.policy}: {error}") from None
    else:
        solution = solve_mdp(game, args.method, theta=args.theta, k=args.k, temperature=temperature)
    args.temperature = temperature
    emit(_document(game, label, solution, args), _text(game, label, solution, args), args.json)
    return 0


def _document(game: Any, label: str, solution: Any, args: argparse.Namespace) -> dict[str, Any]:
    actions = solution.actions
    return {
        "game": label,
        "method": solution.method,
        "gamma": solution.gamma,
        "theta": solution.theta,
        "k": args.k if args.method == "modified-policy-iteration" else None,
        "temperature": args.temperature,
        "sweeps": solution.sweeps,
        "iterations": solution.iterations,
        "residual": solution.residual,
        "error_bound": solution.error_bound,
        "value": solution.value(game.initial),
        "states": list(game.state_names),
        "actions": list(game.action_names[0]),
        "terminal": [bool(t) for t in game.terminal],
        "initial": game.initial,
        "values": solution.values,
        "policy": solution.policy,
        "greedy": [None if a < 0 else int(a) for a in actions],
        "q": solution.q,
    }


_DESCRIPTIONS = {
    "value-iteration": "value iteration",
    "policy-iteration": "policy iteration (exact evaluation)",
    "modified-policy-iteration": "modified policy iteration",
    "policy-evaluation": "iterative policy evaluation",
    "soft-value-iteration": "soft value iteration",
    "soft-policy-iteration": "soft policy iteration (exact soft evaluation)",
    "soft-policy-evaluation": "soft policy evaluation (linear solve)",
}


def _header(game: Any, label: str, solution: Any, args: argparse.Namespace) -> list[str]:
    import numpy as np

    method = _DESCRIPTIONS[solution.method]
    if solution.method == "modified-policy-iteration":
        method += f", k = {args.k}"
    if solution.method in ("policy-evaluation", "soft-policy-evaluation"):
        method += " of " + ("the uniform policy" if args.policy is None else f"policy {args.policy}")
    if solution.method.startswith("soft-"):
        method += f", temperature {args.temperature:g}"
    terminal = int(np.sum(game.terminal))
    lines = [f"{label}: {method}, gamma {solution.gamma:g}, {game.num_states} states ({terminal} terminal), "
             f"{game.num_actions[0]} actions"]
    if solution.method == "policy-iteration":
        steps = f"{solution.iterations} policies evaluated until the greedy policy was stable"
    elif solution.method == "soft-policy-iteration":
        steps = f"{solution.iterations} improvements until the Boltzmann policy moved less than theta {solution.theta:g}"
    elif solution.method == "soft-policy-evaluation":
        steps = "one linear solve"
    else:
        steps = f"{solution.sweeps} sweeps" + (f", {solution.iterations} improvements"
                                               if solution.method == "modified-policy-iteration" else "")
        steps += f" (theta {solution.theta:g})"
    if solution.residual == 0.0:
        bound = " (the values are a fixed point)"
    elif np.isfinite(solution.error_bound):
        bound = f", so values within {solution.error_bound:.3g} of the exact ones"
    else:
        bound = ""
    lines.append(f"{steps}; Bellman residual {solution.residual:.3g}{bound}")
    lines.append(f"value at the initial distribution: {solution.value(game.initial):.6f}")
    return lines


def _action_label(game: Any, solution: Any, s: int) -> str:
    import numpy as np

    row = solution.policy[s]
    names = game.action_names[0]
    if np.isclose(row.max(), 1.0):
        return names[int(np.argmax(row))]
    return " ".join(f"{names[a]}:{p:.3g}" for a, p in enumerate(row) if p > 1e-12)


def _text(game: Any, label: str, solution: Any, args: argparse.Namespace) -> str:
    from games.mdp import grid_layout, is_blackjack

    lines = _header(game, label, solution, args)
    control = solution.method != "policy-evaluation"
    layout = grid_layout(game)
    if layout is not None:
        lines += _grid(game, solution, layout, control)
    elif is_blackjack(game) and control:
        lines += _blackjack(solution)
    elif game.num_states <= _LISTED_STATES:
        rows = [(game.state_names[s], "terminal" if game.terminal[s] else f"{solution.values[s]:.6f}",
                 "" if game.terminal[s] else _action_label(game, solution, s)) for s in range(game.num_states)]
        lines += ["", table(["state", "value", "policy" if control else "evaluated policy"], rows)]
    else:
        lines += _counts(game, solution, control)
    return "\n".join(lines)


def _grid(game: Any, solution: Any, layout: Any, control: bool) -> list[str]:
    from games.mdp import reachable_states

    names = game.action_names[0]
    symbols = [_ARROWS.get(name, name[:1]) for name in names]
    shown = reachable_states(game) & ~game.terminal
    policy_rows, value_rows = [], []
    for r in range(layout.rows):
        cells, values = [], []
        for c in range(layout.cols):
            s = layout.cells[r][c]
            letter = layout.letters[r][c]
            if not shown[s]:
                cells.append(letter)
                values.append(f"{letter:>8}")
            else:
                cells.append(symbols[int(solution.actions[s])])
                values.append(f"{solution.values[s]:8.3f}")
        policy_rows.append(" ".join(cells))
        value_rows.append(" ".join(values))
    legend = ", ".join(f"{symbol} {name}" for symbol, name in zip(symbols, names))
    note = "terminal and unreachable cells show their map letter"
    out = ["", f"values ({note}):", *value_rows]
    if control:
        out = ["", f"policy ({legend}; {note}):", *policy_rows] + out
    return out


def _blackjack(solution: Any) -> list[str]:
    from games.mdp import blackjack_state

    dealers = ["A"] + [str(d) for d in range(2, 11)]
    out = []
    for ace in (True, False):
        out += ["", f"{'usable ace' if ace else 'no usable ace'}: S stick, H hit (player sum by dealer card)",
                "sum  " + " ".join(f"{d:>2}" for d in dealers)]
        for total in range(21, 11, -1):
            marks = ["H" if solution.actions[blackjack_state(total, d, ace)] == 1 else "S" for d in range(1, 11)]
            out.append(f"{total:>3}  " + " ".join(f"{m:>2}" for m in marks))
    hits_low = all(solution.actions[blackjack_state(t, d, False)] == 1 for t in range(4, 12) for d in range(1, 11))
    naturals = {"S" if solution.actions[blackjack_state(21, d, True, True)] == 0 else "H" for d in range(1, 11)}
    out += ["", f"hard sums 4-11: {'hit against every dealer card' if hits_low else 'see --json'}; "
            f"a natural: {'stick' if naturals == {'S'} else 'see --json'}"]
    return out


def _counts(game: Any, solution: Any, control: bool) -> list[str]:
    import numpy as np

    live = ~np.asarray(game.terminal)
    values = solution.values[live]
    lines = ["", f"values over the {int(live.sum())} live states: min {values.min():.6f}, "
             f"mean {values.mean():.6f}, max {values.max():.6f}"]
    if control:
        counts = np.bincount(solution.actions[live], minlength=game.num_actions[0])
        rows = [(name, int(n)) for name, n in zip(game.action_names[0], counts)]
        lines += ["", table(["action", "states where it is chosen"], rows)]
    lines.append("(--json lists every state's value and policy)")
    return lines
