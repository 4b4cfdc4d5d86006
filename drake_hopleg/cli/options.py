"""Command-line options shared by several commands and studies."""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

from drake_hopleg.landing.learn import PAPER_TRIALS
from drake_hopleg.landing.objective import LEG_RLPF_WEIGHTING
from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.learning.parallel import ClusterError, StalledError, make_executor
from drake_hopleg.scenario import Scenario, load_scenario, scenario_names


def add_scenario_arguments(parser: Any, *, height: bool = True) -> None:
    """Adds --case, --config, --set FIELD=VALUE (repeatable) and --height to an ArgumentParser.

    Read back with `scenario_from_args`: the named case, then the --config file over it, then
    each --set, then --height (the one loader, `drake_hopleg.scenario.load_scenario`).
    """
    parser.add_argument("--case", choices=scenario_names(), default="compliant",
                        help="a named scenario of drake_hopleg/scenarios.yaml: the paper's "
                             "cases compliant, rigid, or the soft pad (default compliant)")
    parser.add_argument("--config", type=Path, default=None,
                        help="YAML file of overrides on top of the case")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="FIELD=VALUE",
                        help="override one field, e.g. --set transmission.stiffness=2000 "
                             "(repeatable; after --config)")
    if height:
        parser.add_argument("--height", type=float, default=None,
                            help="drop clearance [m] (default: the scenario's, 0.2)")


def scenario_from_args(args: Any) -> Scenario:
    """The validated scenario of the options of `add_scenario_arguments`.

    Raises:
        ConfigError: naming the field (and the allowed range).
    """
    text = None
    if args.config is not None:
        from drake_hopleg.scenario import read_config_text

        text = read_config_text(args.config)
    overrides = list(args.overrides)
    if getattr(args, "height", None) is not None:
        overrides.append(f"drop.drop_height={args.height!r}")
    return load_scenario(args.case, text=text, overrides=overrides)


def add_reflex_arguments(parser: Any) -> None:
    """Adds the exclusive --reflex t1,t2,theta_r and --reflex-file FILE options."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--reflex", help="t1,t2,theta_r [s since release, s, rad > 0 retracts]; "
                                        "a negative t1 as in --reflex -0.1,0.2,0.3 is read too")
    group.add_argument("--reflex-file", type=Path,
                       help="reflex YAML (e.g. best_reflex.yaml of `hopleg learn`)")


_NEGATIVE = re.compile(r"^-\.?\d")  # a value that starts like a negative number


def joined_negative_values(argv: Sequence[str] | None, flags: Sequence[str]) -> list[str]:
    """`argv` (default: sys.argv[1:]) with ``FLAG -0.1,0.2,0.3`` written ``FLAG=-0.1,0.2,0.3``
    for each value option in `flags`: argparse (before Python 3.13) takes a value that starts
    with "-" and is not a plain number (a list, an exponent) for an option and reports the
    value as missing."""
    argv = list(sys.argv[1:] if argv is None else argv)
    out: list[str] = []
    index = 0
    while index < len(argv):
        item = argv[index]
        if item in flags and index + 1 < len(argv) and _NEGATIVE.match(argv[index + 1]):
            out.append(f"{item}={argv[index + 1]}")
            index += 2
            continue
        out.append(item)
        index += 1
    return out


def reflex_from_args(args: Any) -> Reflex | None:
    """The reflex of --reflex / --reflex-file, or None when neither is given."""
    if getattr(args, "reflex", None) is not None:
        return Reflex.parse(args.reflex)
    if getattr(args, "reflex_file", None) is not None:
        return Reflex.read(args.reflex_file)
    return None


def add_learning_arguments(parser: Any, *, default_trials: int = PAPER_TRIALS) -> None:
    """Adds --reflex-dir, --trials, --seed, --workers, --weighting to an ArgumentParser."""
    parser.add_argument("--reflex-dir", type=Path, default=None,
                        help="folder with best_reflex_<case>[_<restrict>].yaml (e.g. from "
                             "fig7_learning_convergence); missing reflexes are learned here")
    parser.add_argument("--trials", type=int, default=None,
                        help=f"RLPF trials per learning run (default {default_trials}; "
                             "--quick: 24)")
    parser.add_argument("--seed", type=int, default=0, help="RLPF seed (default 0)")
    parser.add_argument("--workers", type=int, default=2,
                        help="worker processes for the learning (default 2; 1 = serial)")
    parser.add_argument("--weighting", choices=("sharpened", "raw"), default=LEG_RLPF_WEIGHTING,
                        help="RLPF importance weights (default %(default)s)")


def learning_trials(args: Any, *, quick_trials: int = 24) -> int:
    """The trial budget from parsed --trials / --quick."""
    if args.trials is not None:
        return int(args.trials)
    return quick_trials if args.quick else PAPER_TRIALS


def maybe_executor(workers: int | None) -> Executor | None:
    """A process pool (`learning.parallel.make_executor`) for workers > 1, else None (serial).

    The pool is shared by learning runs of several scenarios, so its workers build each drop
    diagram on first use (the rollout executor of one objective warms them up front)."""
    return make_executor(workers) if workers is not None and workers > 1 else None


def scenario_with_reflex_from_args(args: Any, *, prog: str) -> Scenario:
    """The scenario of the scenario options with --reflex / --reflex-file applied (validated).

    A timed reflex that starts at or after the horizon would never act: refused.  An inactive
    reflex (theta_r = 0 or t2 = t1) is said on stderr, so that "no reflex" is never silent.

    Raises:
        ConfigError: naming the field.
    """
    import sys

    from drake_hopleg.scenario import ConfigError, validate

    config = scenario_from_args(args)
    reflex = reflex_from_args(args)
    if reflex is None:
        return config
    horizon = config.drop.horizon
    if reflex.active and config.reflex.trigger == "time" and reflex.t1 >= horizon:
        raise ConfigError(f"reflex.t1 = {reflex.t1:g} s is not before the horizon "
                          f"drop.horizon = {horizon:g} s: the reflex would never act")
    if not reflex.active:
        print(f"{prog}: the reflex is inactive (theta_r = 0 or t2 = t1): no reflex",
              file=sys.stderr)
    return validate(reflex.applied_to(config))


def check_parallel_flags(workers: int | None, scheduler: str | None,
                         timeouts: Mapping[str, float] | None = None) -> None:
    """The checks of --workers, --scheduler and the timeouts of every command that runs on
    workers (learn, sweep, robust), before any work; the scheduler's reachability is
    `learning.parallel.check_scheduler`.

    Args:
        workers: --workers (None: the command's default).
        scheduler: --scheduler (None, "local" or an address).
        timeouts: {flag: seconds} of the command's timeout options.

    Raises:
        ValueError: naming the flag and what it allows.
    """
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ValueError(f"--workers must be an integer >= 1, got {workers}")
    if workers is not None and scheduler not in (None, "local"):
        raise ValueError(f"--workers cannot be combined with --scheduler {scheduler} (the "
                         "remote cluster decides its workers; --workers goes with no "
                         "scheduler or 'local')")
    if scheduler is not None and scheduler != "local" and "://" not in scheduler:
        raise ValueError(f"--scheduler must be 'local' or an address like tcp://host:8786, "
                         f"got {scheduler!r}")
    for flag, value in (timeouts or {}).items():
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{flag} must be a finite number of seconds > 0, got {value}")


def run_reporting_errors(prog: str, body: Callable[[], int], *,
                         saved: Callable[[], str] = lambda: "",
                         usage: tuple[type[BaseException], ...] = ()) -> int:
    """Runs a command's `body` and turns what ends it early into one line on stderr and an
    exit code, as every long command does (learn, sweep, robust, explore, reproduce):

    - bad input, an unusable --out or a scheduler that is not one (ValueError, e.g.
      ConfigError or OutputFolderError; ConnectionError; the command's own `usage` errors):
      exit 2;
    - a cluster without workers or a run where nothing finishes for too long (ClusterError,
      StalledError): exit 1, with `saved()` (what is kept and how to go on);
    - Ctrl+C: exit 130, with `saved()`.
    """
    def hint() -> str:
        text = saved()
        return f"; {text}" if text else ""

    try:
        return body()
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted{hint()}", file=sys.stderr)
        return 130
    except (ClusterError, StalledError) as error:
        print(f"{prog}: error: {error}{hint()}", file=sys.stderr)
        return 1
    except (ValueError, ConnectionError, *usage) as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2
