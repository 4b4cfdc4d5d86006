"""The claims on the ground reaction force: claim 2 (the compliant leg's GRF is larger) and the
paper's 1600 N peak, each force named for what it is.

The touchdown force of the paper's linear ground jumps to D v0 the instant the foot lands and
decays within about a millisecond, so a 1 ms series cannot hold it and a value from one method
must never be compared with a value from another.  Claim 2 compares like with like
(`touchdown_peaks`): both legs' touchdown peaks re-simulated at the same fine step
(`drake_hopleg.claims.evidence.touchdown_close_up`, 0.1 ms) when those runs are there, else both
legs' closed-form D v0; the other method is shown beside it.  The closed-form value at
touchdown is D v0 with v0 the foot's speed: D sqrt(2 g h) for a free fall, a little less with
the slider damping, and different again when a reflex moves the foot before touchdown.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from drake_hopleg.claims.evidence import CaseEvidence, ForcePeaks, GroundForces
from drake_hopleg.claims.verdicts import DIFFERS, FAIL, PASS, ClaimRow
from drake_hopleg.model.ground import point_mass_peak_force
from drake_hopleg.model.kinematics import total_mass
from drake_hopleg.trial.flight import free_fall_time

GRF_EQUAL_TOLERANCE = 0.02  # relative difference below which two GRF peaks are "equal"
PAPER_PEAK_FORCE = 1600.0  # N, Sec. V: "The peak impact force ... can reach 1600 N"
PEAK_FORCE_TOLERANCE = 0.15  # relative: the touchdown force "reaches" 1600 N within this
# A 0.1 ms close-up of a free fall's touchdown resolves D v0 to within this fraction (the
# discrete contact averages the decaying spike over its first step; measured: -7 % at 0.1 ms,
# -0.7 % at 0.01 ms on the paper's ground).
CLOSE_UP_TOLERANCE = 0.10


def touchdown_peaks(compliant: CaseEvidence, rigid: CaseEvidence,
                    grounds: Sequence[GroundForces] = ()) -> dict[str, float | str]:
    """Both legs' touchdown forces by ONE method [N]: the close-ups of `grounds[0]` (runs named
    "<case>, no reflex" and "<case>, best reflex") when all four are there and finite, else the
    closed-form D v0 of each leg's metrics.  Keys: method, step (s, close-ups only), and
    <case>_<run> for case in (compliant, rigid), run in (best, no_reflex), each with its closed
    form beside it (<case>_<run>_dv0)."""
    dv0 = {f"{e.name}_{run}_dv0": m.touchdown_grf
           for e in (compliant, rigid)
           for run, m in (("best", e.best_metrics), ("no_reflex", e.no_reflex))}
    runs: dict[str, ForcePeaks] = {r.run: r for r in grounds[0].runs} if grounds else {}
    names = {f"{e.name}_{run}": f"{e.name}, {label}" for e in (compliant, rigid)
             for run, label in (("best", "best reflex"), ("no_reflex", "no reflex"))}
    close = {key: runs[name].close_up for key, name in names.items() if name in runs}
    if len(close) == len(names) and all(math.isfinite(v) for v in close.values()):
        step = runs[names["compliant_best"]].close_up_step
        return dict(method=f"touchdown re-simulated at a {1e3 * step:g} ms step", step=step,
                    **close, **dv0)
    return dict(method="closed form D v0", step=math.nan,
                **{key: dv0[f"{key}_dv0"] for key in names}, **dv0)


def claim_compliant_larger_grf(compliant: CaseEvidence, rigid: CaseEvidence, *,
                               grounds: Sequence[GroundForces] = (),
                               equal_tolerance: float = GRF_EQUAL_TOLERANCE) -> ClaimRow:
    """Claim 2: the touchdown peaks of both legs by one method (`touchdown_peaks`), then the
    deceleration phase after the touchdown spike (the 1 ms trial resolves it)."""
    peaks = touchdown_peaks(compliant, rigid, grounds)
    c, r = peaks["compliant_best"], peaks["rigid_best"]
    c0, r0 = peaks["compliant_no_reflex"], peaks["rigid_no_reflex"]
    rel = (c - r) / r if r > 0 else math.nan
    cb, rb = compliant.body_grf_best, rigid.body_grf_best
    rel_body = (cb - rb) / rb if rb > 0 else math.nan
    if abs(rel) <= equal_tolerance:
        spike = (f"the touchdown peaks are equal within {100 * equal_tolerance:.1f}% "
                 f"({100 * rel:+.1f}%: the ground damper's D*v spike, set by the foot's speed "
                 "at touchdown, not by Kh)")
        if abs(rel_body) <= equal_tolerance:
            verdict, reason = DIFFERS, spike + "; so is the deceleration phase"
        elif rel_body > 0:
            verdict, reason = PASS, spike + (f"; during the deceleration the compliant GRF "
                                             f"is {100 * rel_body:.0f}% larger")
        else:
            verdict, reason = FAIL, spike + (
                f"; during the deceleration the compliant GRF is {100 * -rel_body:.0f}% "
                "SMALLER (the soft leg decelerates the body over a longer time): here the "
                "compliant leg protects the joint and lowers the GRF")
    else:
        peak = (f"touchdown peak: compliant {100 * abs(rel):.1f}% "
                f"{'larger' if rel > 0 else 'smaller'}")
        body = (f"deceleration phase: compliant {100 * abs(rel_body):.0f}% "
                f"{'larger' if rel_body > 0 else 'smaller'}")
        verdict = (PASS if rel > 0 else FAIL) if (rel > 0) == (rel_body > 0) else DIFFERS
        reason = f"{peak}; {body}"
        if verdict == DIFFERS:
            reason += (" (the touchdown spike follows the foot's speed at touchdown, which the "
                       "reflex's pre-impact retraction sets; the deceleration phase follows Kh)")
    other = ("" if peaks["method"] == "closed form D v0" else
             f"; closed form D v0: compliant {peaks['compliant_best_dv0']:.0f}, rigid "
             f"{peaks['rigid_best_dv0']:.0f}")
    return ClaimRow(
        "compliant_larger_grf", "V-B",
        "The compliant case has minimized the joint torque more than the rigid case while the "
        "ground reaction force is larger.",
        "normal GRF in the 100 ms after impact, best reflex of each case: the touchdown peak "
        "of both legs by one method (both re-simulated at the same fine step, else both the "
        "closed-form D v0) and, after the touchdown spike, the simulated deceleration peak [N]",
        "compliant > rigid",
        f"touchdown ({peaks['method']}): compliant {c:.0f}, rigid {r:.0f} (no reflex: "
        f"{c0:.0f} vs {r0:.0f}){other}; after the touchdown spike: compliant {cb:.0f}, rigid "
        f"{rb:.0f} (no reflex: {compliant.body_grf_no_reflex:.0f} vs "
        f"{rigid.body_grf_no_reflex:.0f})",
        verdict, reason,
        dict(compliant=c, rigid=r, compliant_no_reflex=c0, rigid_no_reflex=r0,
             compliant_body=cb, rigid_body=rb, relative=rel, relative_body=rel_body,
             method=peaks["method"], step=peaks["step"],
             compliant_dv0=peaks["compliant_best_dv0"], rigid_dv0=peaks["rigid_best_dv0"]))


def _finite_max(*values: float) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return max(finite) if finite else math.nan


def _largest(forces: GroundForces, name: str) -> tuple[float, str]:
    """The largest value of field `name` over the runs of `forces`, and its run."""
    values = {r.run: getattr(r, name) for r in forces.runs if math.isfinite(getattr(r, name))}
    if not values:
        return math.nan, ""
    run = max(values, key=values.get)
    return values[run], run


def claim_peak_impact_force(compliant: CaseEvidence, rigid: CaseEvidence, *,
                            grounds: Sequence[GroundForces] = (),
                            tolerance: float = PEAK_FORCE_TOLERANCE) -> ClaimRow:
    """The paper's 1600 N against the model's normal GRF of the 0.2 m drops, each value named
    for what it is: the simulated series' peak (1 ms samples), the touchdown re-simulated at a
    0.1 ms step, and the ground law's closed-form value at touchdown D v0 (which a sampled series
    cannot hold: the spike decays within about a millisecond).  `grounds[0]` holds the runs on
    the paper's ground; further grounds (the soft pad of the experiment) are shown beside it.
    Graded on D v0, the force the simulation converges to as its step shrinks (on a ground whose
    law has no D v0, on the largest simulated value), within `tolerance` of 1600 N."""
    config = compliant.config
    g, h = config.drop.gravity, config.drop.drop_height
    mass = total_mass(config)
    velocity = g * free_fall_time(h, g)  # the free-fall impact speed sqrt(2 g h) [m/s]
    point = point_mass_peak_force(mass, velocity, config.ground.stiffness, config.ground.damping)
    if not grounds:  # the metrics alone: the sampled series and D v0
        grounds = [GroundForces("paper's ground", config.ground.stiffness, config.ground.damping,
                                [ForcePeaks(f"{e.name}, {label}", m.sampled_peak_grf, math.nan,
                                            m.touchdown_grf)
                                 for e in (compliant, rigid)
                                 for label, m in (("no reflex", e.no_reflex),
                                                  ("best reflex", e.best_metrics))])]
    paper_ground = grounds[0]
    sampled, sampled_run = _largest(paper_ground, "sampled")
    close, close_run = _largest(paper_ground, "close_up")
    touchdown, touchdown_run = _largest(paper_ground, "touchdown")
    simulated = _finite_max(sampled, close)
    graded = touchdown if math.isfinite(touchdown) else simulated
    rel = graded / PAPER_PEAK_FORCE - 1.0
    ok = abs(rel) <= tolerance
    step_ms = 1e3 * (paper_ground.runs[0].close_up_step if paper_ground.runs else math.nan)
    value = (f"{paper_ground.ground} (K = {paper_ground.stiffness:g} N/m, D = "
             f"{paper_ground.damping:g} N s/m): simulated {sampled:.0f} N (1 ms samples, "
             f"{sampled_run})")
    if math.isfinite(close):
        value += f", {close:.0f} N at a {step_ms:g} ms step ({close_run})"
    value += (f"; closed form at touchdown D v0 = {touchdown:.0f} N ({touchdown_run}); a rigid "
              f"{mass:.2f} kg point mass: {point:.0f} N")
    data = dict(paper=PAPER_PEAK_FORCE, sampled=sampled, close_up=close, touchdown=touchdown,
                graded=graded, point_mass=point, relative=rel)
    others = []
    for other in grounds[1:]:
        o_sampled, _ = _largest(other, "sampled")
        o_close, _ = _largest(other, "close_up")
        o_touchdown, _ = _largest(other, "touchdown")
        o_simulated = _finite_max(o_sampled, o_close)
        value += (f"; {other.ground} (K = {other.stiffness:g} N/m, D = {other.damping:g} N s/m):"
                  f" simulated {o_sampled:.0f} N (1 ms samples)"
                  + (f", {o_close:.0f} N at a {step_ms:g} ms step" if math.isfinite(o_close)
                     else "") + f", D v0 = {o_touchdown:.0f} N")
        appears = abs(o_simulated / PAPER_PEAK_FORCE - 1.0) <= tolerance
        others.append(f"on the {other.ground} the largest simulated force is "
                      f"{o_simulated:.0f} N: 1600 N {'appears' if appears else 'does not appear'}"
                      " (the body's deceleration on the spring, not a touchdown spike, sets it)")
        key = other.ground.replace(" ", "_").replace("'", "")
        data.update({f"{key}_sampled": o_sampled, f"{key}_close_up": o_close,
                     f"{key}_touchdown": o_touchdown})
    if ok:
        reason = f"within {100 * tolerance:.0f}% of 1600 N"
    else:
        reason = (f"D v0 is {100 * rel:+.0f}% vs 1600 N: the linear ground's force jumps to D v "
                  "the instant the foot lands, whatever the leg does after it (a little below "
                  "D sqrt(2 g h): the slider damping slows the fall), and decays within about a "
                  "millisecond, so a sampled series shows less the coarser it is"
                  + (f" ({sampled:.0f} N at 1 ms samples, {close:.0f} N at {step_ms:g} ms)"
                     if math.isfinite(close) else f" ({sampled:.0f} N at 1 ms samples)")
                  + ("; the paper's 1600 N lies between the sampled peak and D v0"
                     if sampled < PAPER_PEAK_FORCE < touchdown else ""))
    reason = "; ".join([reason, *others])
    return ClaimRow(
        "peak_impact_force", "V",
        "The peak impact force for the given drop height can reach 1600 N.",
        f"largest normal GRF of the {h:g} m drops (both cases, with and without reflex), "
        "simulated and at touchdown in closed form [N]",
        "up to 1600 N", value, PASS if ok else DIFFERS, reason, data)
