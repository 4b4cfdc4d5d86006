"""The `hopleg` command: one subcommand per job, each a module with its own `main(argv)`.

    hopleg drop       one drop, metrics table, time series, Fig. 8-style plot
    hopleg diagram    write diagrams/drop_diagram.dot and .svg
    hopleg bench      drop speed and accuracy benchmark
    hopleg model      regenerate urdf/hopleg.urdf from the default configuration
    hopleg learn      learn the landing reflex with RLPF (or a baseline)
    hopleg sweep      the safe-landing envelope
    hopleg view       meshcat playback of a drop (and an offline HTML file)
    hopleg explore    live explorer: sliders for the drop, the drive and the reflex
    hopleg reproduce  every study of the paper into one report
    hopleg robust     sensitivity, robust reflex, held-out comparison, envelope under uncertainty
    hopleg identify   fit the model to recorded drop tests, with intervals and predictions
"""

from __future__ import annotations

import importlib
import sys

COMMANDS: dict[str, tuple[str, str]] = {
    "drop": ("drake_hopleg.cli.drop", "one drop: metrics, time series, Fig. 8-style plot"),
    "diagram": ("drake_hopleg.cli.diagram", "export the drop diagram (.dot, .svg)"),
    "bench": ("drake_hopleg.cli.bench", "drop speed and accuracy benchmark"),
    "model": ("drake_hopleg.cli.model", "regenerate urdf/hopleg.urdf"),
    "learn": ("drake_hopleg.cli.learn", "learn the landing reflex (RLPF, baselines)"),
    "sweep": ("drake_hopleg.cli.sweep", "safe-landing envelope sweep"),
    "view": ("drake_hopleg.cli.view", "meshcat playback of a drop"),
    "explore": ("drake_hopleg.cli.explore", "live explorer: sliders, drop, learn, save"),
    "reproduce": ("drake_hopleg.cli.reproduce", "run every study into one report"),
    "robust": ("drake_hopleg.cli.robust", "sensitivity, robust reflex, envelope under uncertainty"),
    "identify": ("drake_hopleg.cli.identify", "fit the model to recorded drop tests"),
}


def _usage() -> str:
    lines = ["usage: hopleg COMMAND [options]   (hopleg COMMAND --help for its options)", "",
             "commands:"]
    lines += [f"  {name:<10} {text}" for name, (_, text) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"hopleg: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
