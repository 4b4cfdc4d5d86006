"""hopleg explore: the live explorer, sliders and buttons on Meshcat.

    hopleg explore [--case compliant|rigid] [--config F] [--set FIELD=VALUE] [--height H]
                   [--host H] [--port P] [--save FILE] [--learn-trials N] [--duration S]
                   [--max-idle S]

Prints the Meshcat URL and serves until Ctrl+C (or --duration / --max-idle seconds).  Meshcat
listens on this machine only (localhost) unless --host says otherwise (--host 0.0.0.0: every
interface, for a browser on another machine; the page then controls this process).  In the
page (Open Controls): sliders for the drop height, K_h, the outer PD gains K_p and K_d, the
reflex (t1 after the predicted impact, duration, theta_r) and the drive's current limit
(0 off, 1 on); buttons "compliant case" / "rigid case", "drop" (simulate at the accurate
fidelity and replay: the leg, a green arrow at the foot for the contact force, the torque
chart against the limits, tau* and the safety margins as text), "learn reflex (quick)" and
"save scenario" (a YAML that `hopleg drop --config FILE` reproduces).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from drake_hopleg.cli.options import add_scenario_arguments, run_reporting_errors
from drake_hopleg.results import OutputFolderError, prepare_output_folder
from drake_hopleg.scenario import ConfigError, load_scenario, read_config_text
from drake_hopleg.viz.explorer import LEARN_TRIALS


def main(argv: Sequence[str] | None = None) -> int:
    """`hopleg explore`; Ctrl+C before the page serves (during the first drop) is one line."""
    return run_reporting_errors("hopleg explore", lambda: _explore(argv))


def _explore(argv: Sequence[str] | None) -> int:
    parser = argparse.ArgumentParser(prog="hopleg explore", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_arguments(parser)
    parser.add_argument("--host", default="localhost",
                        help="the interface Meshcat listens on (default %(default)s: this "
                             "machine only; 0.0.0.0 or '*': every interface)")
    parser.add_argument("--port", type=int, default=None,
                        help="Meshcat port (default: the first free one from 7000; 0: any)")
    parser.add_argument("--save", type=Path, default=Path("explorer_scenario.yaml"),
                        help="the YAML file \"save scenario\" writes (default %(default)s)")
    parser.add_argument("--learn-trials", type=int, default=LEARN_TRIALS,
                        help="RLPF trials of \"learn reflex (quick)\" (default %(default)s)")
    parser.add_argument("--duration", type=float, default=None,
                        help="stop after this many seconds [s] (default: run until Ctrl+C)")
    parser.add_argument("--max-idle", type=float, default=None,
                        help="stop after this many seconds without a slider or button [s]")
    args = parser.parse_args(argv)
    if args.port is not None and not 0 <= args.port <= 65535:
        parser.error(f"--port: must be in [0, 65535], got {args.port}")
    if not 1 <= args.learn_trials <= 1000:
        parser.error(f"--learn-trials: must be in [1, 1000], got {args.learn_trials}")
    for name in ("duration", "max_idle"):
        value = getattr(args, name)
        if value is not None and not value >= 0.0:
            parser.error(f"--{name.replace('_', '-')}: must be >= 0 s, got {value}")
    overrides = list(args.overrides)
    if args.height is not None:
        overrides.append(f"drop.drop_height={args.height!r}")
    try:
        text = read_config_text(args.config) if args.config is not None else None
        load_scenario(args.case, text=text, overrides=overrides)  # fail before serving
        # "save scenario" must be able to write there: checked now, not at the click.
        prepare_output_folder(args.save.parent, files=(args.save.name,), flag="--save")
    except (ConfigError, OutputFolderError) as err:
        parser.error(str(err))

    from drake_hopleg.viz.explorer import Explorer, start_meshcat

    try:
        meshcat, where = start_meshcat(host=args.host, port=args.port)
    except OSError as err:
        print(f"hopleg explore: {err}", file=sys.stderr)
        return 2
    try:
        explorer = Explorer(meshcat, case=args.case, config_text=text, overrides=overrides,
                            save_path=args.save, learn_trials=args.learn_trials)
    except ConfigError as err:
        parser.error(str(err))
    report = explorer.drop()  # the page opens on a landing
    if report is not None:
        print("\n".join(report.lines))
    print(f"explorer at {meshcat.web_url()} ({where}; open the controls, top right); "
          "press Ctrl+C to quit", flush=True)
    reason = explorer.run(duration=args.duration, max_idle=args.max_idle)
    explorer.close()
    print(f"explorer stopped ({reason})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
