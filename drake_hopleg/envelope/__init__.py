"""The safe-landing envelope: how high can the leg drop without breaking its gearbox?

For one grid point (transmission stiffness Kh, active impedance Kp/Kd, reflex strategy) the
*safe height* is the largest foot clearance h [m] from which a drop is safe
(`drake_hopleg.trial.safety.safety_check`):

    peak |tau| < safety.link_torque_limit          (the harmonic drive, 123 N m)
    peak |N Kt i| / N <= safety.motor_torque_limit (the motor, 1.53 N m motor side)
    peak |i| <= controller.current_limit           (the drive's current)
    the drop did not fail (diverged, foot through the ground, no touchdown)

The voltage limit is a hard clamp of the controller, never "violated"; its saturation fraction is
recorded.  The height is found by bracketing + bisection (`max_safe_height`), which assumes that
safety is monotone in h (safe below some h*, unsafe above); `tests/test_envelope.py` checks the
peak link torque does grow with h on the real leg.

Strategies (`STRATEGIES`):

- ``none``: no reflex; the impedance controller holds the knee at 90 deg.
- ``learned`` and ``detected`` are *layered* on ``none``: the leg lands without a reflex from
  heights up to the passive safe height h0 of its (Kh, Kp, Kd), and with the reflex above it
  (the switch is set by the height estimate; a retraction is not wanted for a 2 cm step: while
  standing it and the re-extension after it load the gearbox more than the landing does).  The
  reported safe height is the top of the reflex's safe range if the reflex is safe at h0 (so the
  two safe ranges join; found by bisection from h0 upwards), else h0 itself
  (``reflex_extends = false``).  Measured on this leg, a fixed reflex alone is unsafe at small
  heights that are safe without it, so "reflex from h = 0" would not be monotone in h.
- ``learned``: a retraction reflex learned with RLPF (`drake_hopleg.learning`, sharpened
  weights, prior = no reflex) on a reduced budget (`SweepSettings.learning_trials`) at a
  reference height: h0 + `SweepSettings.reference_offset` by default (the edge the reflex is
  meant to push), maximizing the paper's reward exp(-c tau*).  The reflex is learned **once per
  grid point** and kept **fixed relative to the predicted touchdown** t_td(h) =
  `predicted_touchdown_time` (the paper's landing prediction from the height sensor): at every
  bisection height it starts at t_td(h) + (t1 - t_td(h_ref)) (`shifted_reflex`).  It is not
  re-learned per height because (a) that costs the learning budget at every bisection step
  (about x9), and (b) a stochastic optimizer re-run per height makes "safe at h" noisy, which
  breaks the bisection.  RLPF's settings are the leg's (`LEG_RLPF_WEIGHTING`, `LEG_RLPF_BETA`
  of `drake_hopleg.landing.objective`) with n_init = `drake_hopleg.learning.default_n_init`.
  Seeded, so that the learned layer is never below what it could have found
  (`seed_reflexes`): the detected reflex's timed equivalents (the pulse from touchdown +
  detection latency, detected_duration long, each theta_r of the detected grid) are searched
  as candidates besides the learned reflex; where a seed wins or the learned reflex does not
  extend h0, RLPF runs again from the best seed (another budget, the next RLPF seed), learning
  at that seed's edge (its safe height + reference_offset), and the seed stays a candidate, so
  the learner is never below the seed it starts from.  The
  reported height is the highest candidate's, with no reflex (h0) as the floor, so
  none <= learned by construction; "source" ("learned" or "seed") says which one gave it.
- ``detected``: a reflex triggered by the detected contact (``reflex.trigger = "contact"``,
  foot force above ``reflex.contact_force_threshold``, plus ``reflex.detection_latency``), fixed
  shape t1 = 0, t2 = `SweepSettings.detected_duration` after detection; theta_r from the small
  grid `SweepSettings.detected_theta_grid`: the safe height is found for each theta_r and the
  best one is kept.  Purely reactive: no prediction of the impact time.

Horizon.  Every drop is simulated to t_td(h) + `SweepSettings.post_impact_horizon` (0.3 s by
default: every peak of the landing lies within 0.15 s of touchdown), so the flight time scales
with the height and the fast-forwarded flight keeps the cost per trial constant.

Current clamp.  The sweep runs with ``controller.current_limit_enabled = True`` by default (the
drive clamps the voltage so that the current stays within current_limit): without it the motor
limits are exceeded from about 3 cm for every Kh and impedance, and the envelope would only
measure the motor, not the gearbox (`SweepSettings.current_clamp = False` to see it).

Stability.  Each point also records whether the leg settles (`settles`): after a gentle 2 cm
landing the RMS knee velocity over the last 0.5 s of 1.5 s must be below 0.05 rad/s.  Stiff
position gains (Kp >> Kh) limit-cycle at the voltage limit on this leg; such points are flagged
``stable = false`` and left out of the layer comparison.

The sweep (`run_sweep`, `drake_hopleg.envelope.sweep`) runs the grid points through any
`concurrent.futures.Executor` (`drake_hopleg.learning.make_executor`: local processes, or Dask)
with a tqdm bar over points and stores one JSON file per point in ``OUT/points/`` (atomically, as
soon as it is done).  Resume: a point whose file exists, parses and was computed with the same
settings is loaded, not recomputed.  A file that is corrupt, or was computed with other settings,
stops the sweep before anything is computed (`SweepCacheError`, naming the files): it is
recomputed only with ``fresh=True`` (``--fresh``), which recomputes every point.  Since every file
is written atomically, a killed sweep leaves no half-written files; corruption means something
else touched the folder.

Modules, by level:

- `search`: `max_safe_height`, the bracketing + bisection of a monotone safety predicate;
- `point`: `GridPoint`, `make_grid`, `SweepSettings`, the point's scenario, `settles`, the
  strategies and `evaluate_point`;
- `learned`: the learned strategy (`learned_layer`, `seed_reflexes`);
- `sweep`: `run_sweep` and its per-point records (`POINT_FORMAT`), with resume;
- `tables`: `envelope_table` (with `monotonicity_flags`: where the height breaks an ordering
  physics says must hold, flagged, not corrected) and `layer_table`;
- `summary`: the map of max safe height over Kh x gains per strategy (`height_map`,
  `write_envelope_map`: CSV + Markdown) and its narrative (`envelope_summary`, naming the
  reflex behind the learned layer's height: `produced_by`);
- `boundary`: the settling boundary, the softest Kh at which the leg settles, bisected between
  two grid stiffnesses (`settling_boundaries`); below it the leg "does not settle".

Command line: ``hopleg sweep`` (`drake_hopleg.cli.sweep`)::

    hopleg sweep [--quick] [--kh 200,930,6000] [--kp-kd 1000:10,2000:10] \\
                 [--strategies none,learned,detected] [--workers N | --scheduler ADDR] \\
                 [--out DIR] [--fresh] [--seed S]
"""

from drake_hopleg.envelope.learned import seed_reflexes
from drake_hopleg.envelope.point import (
    DEFAULT_IMPEDANCES,
    DEFAULT_KH,
    IMPEDANCE_NAMES,
    QUICK_IMPEDANCES,
    QUICK_KH,
    QUICK_STRATEGIES,
    STRATEGIES,
    GridPoint,
    SweepSettings,
    evaluate_point,
    make_grid,
    point_config,
    settles,
    shifted_reflex,
    sweep_base_config,
)
from drake_hopleg.envelope.search import SafeHeight, max_safe_height, verify_safe_height
from drake_hopleg.envelope.summary import (
    envelope_summary,
    height_map,
    markdown_table,
    write_envelope_map,
)
from drake_hopleg.envelope.sweep import (
    POINT_FORMAT,
    SweepCacheError,
    SweepError,
    SweepResult,
    run_sweep,
)
from drake_hopleg.envelope.tables import (
    LAYER_COLUMNS,
    TABLE_COLUMNS,
    envelope_table,
    layer_table,
    monotonicity_flags,
)

__all__ = [
    "DEFAULT_IMPEDANCES",
    "DEFAULT_KH",
    "IMPEDANCE_NAMES",
    "LAYER_COLUMNS",
    "POINT_FORMAT",
    "QUICK_IMPEDANCES",
    "QUICK_KH",
    "QUICK_STRATEGIES",
    "STRATEGIES",
    "TABLE_COLUMNS",
    "GridPoint",
    "SafeHeight",
    "SweepCacheError",
    "SweepError",
    "SweepResult",
    "SweepSettings",
    "envelope_summary",
    "envelope_table",
    "evaluate_point",
    "height_map",
    "layer_table",
    "make_grid",
    "markdown_table",
    "max_safe_height",
    "monotonicity_flags",
    "verify_safe_height",
    "point_config",
    "run_sweep",
    "seed_reflexes",
    "settles",
    "shifted_reflex",
    "sweep_base_config",
    "write_envelope_map",
]
