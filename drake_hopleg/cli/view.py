"""hopleg view: Meshcat playback of one drop, optionally saved as a self-contained HTML file.

    hopleg view --case compliant|rigid [--config F] [--set FIELD=VALUE] [--height H]
                [--reflex t1,t2,theta_r | --reflex-file best.yaml] [--html out.html] [--no-serve]

The leg (Drake's default visualizer), the ground reaction force (ContactVisualizer: a green arrow
at the foot) and a torque chart of |link torque| (blue) and |reflected motor torque| (orange)
against their limits (`drake_hopleg.viz.playback`).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from drake_hopleg.cli.options import (
    add_reflex_arguments,
    add_scenario_arguments,
    joined_negative_values,
    scenario_with_reflex_from_args,
)
from drake_hopleg.results import atomic_write_text
from drake_hopleg.scenario import ConfigError
from drake_hopleg.viz.playback import (
    FRAMES_PER_SECOND,
    describe,
    playback_config,
    record_drop,
    static_html,
)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hopleg view", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_arguments(parser)
    add_reflex_arguments(parser)
    parser.add_argument("--html", type=Path, help="also write a self-contained HTML playback")
    parser.add_argument("--no-serve", action="store_true",
                        help="do not keep the Meshcat server running (needs --html)")
    parser.add_argument("--fps", type=float, default=FRAMES_PER_SECOND,
                        help="recorded frames per simulated second "
                             f"(default {FRAMES_PER_SECOND:g})")
    args = parser.parse_args(joined_negative_values(argv, ("--reflex",)))
    if args.no_serve and args.html is None:
        parser.error("--no-serve: nothing to show without --html FILE")
    if not args.fps > 0.0:
        parser.error(f"--fps: must be > 0, got {args.fps}")
    try:
        config = playback_config(scenario_with_reflex_from_args(args, prog="hopleg view"))
    except ConfigError as err:
        parser.error(str(err))

    from pydrake.geometry import Meshcat

    meshcat = Meshcat()  # the first free port from 7000
    recording = record_drop(config, meshcat=meshcat, frames_per_second=args.fps)
    label = f"{args.case}" + (", with reflex" if config.reflex.theta_r != 0.0 else ", no reflex")
    caption = describe(recording.result, label=label)
    print("\n".join(caption))
    print(f"recorded {recording.frames} frames; Meshcat at {meshcat.web_url()} "
          "(press the play button under Animations)")
    if args.html is not None:
        atomic_write_text(args.html, static_html(meshcat, caption=caption))
        print(f"wrote {args.html}")
    if args.no_serve:
        return 0
    print("serving; press Ctrl+C to quit")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
