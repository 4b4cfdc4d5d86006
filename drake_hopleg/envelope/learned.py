"""The learned strategy of the envelope: a reflex learned with RLPF at the point, seeded with
the detected reflex's timed equivalents, and the highest of these candidates layered on the
passive search (`learned_layer`; see the package docstring of `drake_hopleg.envelope`).

The reported height is max(learned, seeds, no reflex) by construction, so the layer ordering
none <= learned holds at every point, and the learner is at least as good as its seed: where a
seed beats the first RLPF run, RLPF runs again *from* that seed (its first trial) at the seed's
own edge (its safe height + reference_offset, where a lower tau* is what extends the envelope),
and the seed stays a candidate, so a learner that finds nothing better returns the seed.  The
record says which candidate gave each height ("source": "learned" or "seed";
"source_candidate": e.g. "seed theta_r=0.4"), and keeps the learner's own best height
("learned_safe_height") and the best seed's ("seed_safe_height") beside it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from drake_hopleg.envelope.point import (
    SweepSettings,
    _height_rank,
    _layered,
    _reflex_record,
    _search,
    _trial_at,
    shifted_reflex,
)
from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.scenario import Scenario

__all__ = ["learn_reflex", "learned_layer", "seed_reflexes"]


def seed_reflexes(config: Scenario, settings: SweepSettings) -> list[Reflex]:
    """The timed equivalents of the detected strategy's reflexes, relative to the predicted
    touchdown [s]: the pulse (latency, latency + detected_duration) for each theta_r of
    `SweepSettings.detected_theta_grid`, latency = reflex.detection_latency (a contact is
    detected at the touchdown, plus that latency).  They seed the learned strategy: every one
    is searched as a candidate, and the best one is the first trial of RLPF's second run
    (`learned_layer`)."""
    latency = float(config.reflex.detection_latency)
    return [Reflex(latency, latency + settings.detected_duration, theta_r)
            for theta_r in settings.detected_theta_grid]


def learn_reflex(config: Scenario, settings: SweepSettings, reference_height: float,
                 prior: Reflex | None = None) -> tuple[Reflex, dict[str, Any]]:
    """RLPF on the reflex at `reference_height` [m]: the best reflex relative to the predicted
    touchdown there, and the learning summary stored in the point file.  `prior` (relative to
    the touchdown [s], clipped to the search box) is RLPF's first trial; None: no reflex."""
    from drake_hopleg.landing.objective import LEG_RLPF_BETA, LEG_RLPF_WEIGHTING, DropObjective
    from drake_hopleg.landing.reflex import reflex_space
    from drake_hopleg.learning import RLPF, default_n_init, run_learning

    reference, t_td = _trial_at(config, reference_height, settings)
    before, after = settings.t1_window
    space = reflex_space(t1_bounds=(max(0.0, t_td - before), t_td + after),
                         duration_bounds=(0.0, settings.duration_max),
                         theta_bounds=(0.0, settings.theta_max))
    if prior is None:
        first = Reflex(space.lo[0], space.lo[0], 0.0)
    else:
        t1 = min(max(t_td + prior.t1, space.lo[0]), space.hi[0])
        first = Reflex(t1, t1 + min(prior.duration, space.hi[1]),
                       min(max(prior.theta_r, space.lo[2]), space.hi[2]))
    trials = settings.learning_trials
    optimizer = RLPF(space.dim, budget=trials, seed=settings.seed,
                     n_init=default_n_init(trials), weighting=LEG_RLPF_WEIGHTING,
                     beta=LEG_RLPF_BETA, prior=space.to_unit(first.params()))
    objective = DropObjective.from_config(reference, case="envelope",
                                          fidelity=settings.search_fidelity)
    learned = run_learning(objective, space, optimizer, trials=trials, batch=1, executor=None,
                           progress=False)
    best = Reflex.from_params(learned.best_params)
    relative = Reflex(best.t1 - t_td, best.t2 - t_td, best.theta_r)
    summary = {
        "reference_height": reference_height,
        "reference_touchdown": t_td,
        "t1_after_touchdown": relative.t1,
        "t2_after_touchdown": relative.t2,
        "theta_r": relative.theta_r,
        "reward": learned.best_reward,
        "tau_max_at_reference": learned.best_record["metrics"].get("tau_max"),
        "trials": len(learned.records),
        "failed_trials": sum(bool(r["failed"]) for r in learned.records),
        "fidelity": objective.fidelity,
        "prior": dataclasses.asdict(Reflex(first.t1 - t_td, first.t2 - t_td, first.theta_r)),
    }
    return relative, summary


def learned_layer(config: Scenario, settings: SweepSettings, passive: Mapping[str, Any],
                  lo: float, reference: float) -> dict[str, Any]:
    """The learned strategy: RLPF (first trial: no reflex), then the safe height of every
    candidate, layered on the passive search: the learned reflex and the seeds of
    `seed_reflexes` (the detected reflex's timed equivalents).  Where the learned reflex is
    beaten by a seed or does not extend the passive height, RLPF runs again (same budget, the
    next seed) from the best seed as its first trial, learning at that seed's edge (its safe
    height + reference_offset), and that reflex is a candidate too.  The highest is kept, a
    learned reflex on a tie, so the learner is never below the seed it started from.  Without
    `SweepSettings.learned_seeds`: the learned reflex alone (no reflex stays the floor).

    So the reported height is max(learned, seeds, no reflex) by construction: "source" says
    which ("learned" or "seed"; with reflex_extends false it is the no-reflex seed h0),
    "source_candidate" the candidate, "candidates" every candidate's height [m] and
    "learned_safe_height" the best learned reflex's own.

    Args:
        config: the point's scenario (no reflex, trigger "time").
        settings: the sweep settings.
        passive: the point's passive search (`_search` without reflex).
        lo: the bottom of the reflex search: the passive safe height h0 [m].
        reference: the height the reflex is learned at [m].

    Returns:
        The layered search of the best candidate (as `_layered`) with the entries above, the
        chosen "reflex" (times relative to the predicted touchdown [s]) and "learning" (the
        best learned run's summary; with two runs also "runs", and "trials" their sum).
    """
    def layered(reflex: Reflex) -> dict[str, Any]:
        return _layered(passive, _search(
            config, settings, lambda touchdown: shifted_reflex(reflex, touchdown), lo=lo))

    relative, learning = learn_reflex(config, settings, reference)
    found = [("learned", relative, layered(relative), learning)]
    if settings.learned_seeds:
        found += [(f"seed theta_r={r.theta_r:g}", r, layered(r), None)
                  for r in seed_reflexes(config, settings)]
    best_seed = max(found[1:], key=lambda c: _height_rank(c[2]), default=None)
    if best_seed is not None and (not found[0][2]["reflex_extends"] or (
            _height_rank(best_seed[2]) > _height_rank(found[0][2]))):
        rerun = dataclasses.replace(settings, seed=settings.seed + 1)
        edge = reference
        if best_seed[2]["reflex_extends"] and _height_rank(best_seed[2]) > 0.0:
            edge = min(settings.hi, best_seed[2]["safe_height"] + settings.reference_offset)
        again, learning_again = learn_reflex(config, rerun, edge, prior=best_seed[1])
        learning_again["started_from"] = best_seed[0]
        found.insert(1, ("learned from seed", again, layered(again), learning_again))
    # max keeps the first of equal heights: a learned reflex wins a tie.
    name, reflex, best, _ = max(found, key=lambda c: _height_rank(c[2]))
    out = dict(best)
    for key in ("evaluations", "verify_evaluations"):
        out[key] = sum(f[2][key] for f in found) - (len(found) - 1) * passive[key]
    learned = [f for f in found if f[3] is not None]
    top = max(learned, key=lambda c: _height_rank(c[2]))
    out["source"] = "learned" if name.startswith("learned") and best["reflex_extends"] else "seed"
    out["source_candidate"] = name if best["reflex_extends"] else "no reflex"
    out["reflex"] = _reflex_record(reflex, "predicted touchdown", candidate=name)
    out["learning"] = (top[3] if len(learned) == 1 else
                       {**top[3], "runs": [f[3] for f in learned],
                        "trials": sum(f[3]["trials"] for f in learned)})
    out["learned_safe_height"] = top[2]["safe_height"]
    out["seed_safe_height"] = (best_seed[2]["safe_height"] if best_seed is not None
                               else passive["safe_height"])
    out["candidates"] = {"no reflex": passive["safe_height"],
                         **{f[0]: f[2]["safe_height"] for f in found}}
    return out
