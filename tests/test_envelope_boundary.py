"""The envelope's honesty: the learned layer is never below the seed it starts from and names
which reflex gave its height, the settling boundary is bisected between the grid's
stiffnesses, and a point whose leg does not settle sets neither the colour scale nor the
trend lines."""

from __future__ import annotations

import math

import pytest

from drake_hopleg.envelope import (
    GridPoint,
    SweepSettings,
    envelope_summary,
    envelope_table,
    evaluate_point,
    sweep_base_config,
)
from drake_hopleg.envelope import boundary as boundary_module
from drake_hopleg.envelope import learned as learned_module
from drake_hopleg.envelope.boundary import (
    BOUNDARY_TOL,
    NOT_SETTLING,
    settling_boundaries,
    settling_boundary,
)
from drake_hopleg.envelope.summary import produced_by
from drake_hopleg.landing.reflex import Reflex


def test_the_learner_is_never_below_the_seed_it_starts_from(monkeypatch):
    """A learner that, started from a seed, returns something worse (a tiny retraction): the
    learned layer keeps the seed, says so, keeps the learner's own height beside it, and the
    re-run learns at the seed's edge (its safe height + reference_offset)."""
    calls = []

    def worse_learner(config, settings, reference_height, prior=None):
        calls.append((reference_height, prior))
        return Reflex(0.0, 0.05, 0.01), {"trials": settings.learning_trials, "prior": None}

    monkeypatch.setattr(learned_module, "learn_reflex", worse_learner)
    settings = SweepSettings.quick()
    base = sweep_base_config(settings)
    result = evaluate_point(GridPoint(930.0, 1000.0, 10.0, "learned"), settings, base)
    candidates = result["candidates"]
    seed = "seed theta_r=0.2"
    assert len(calls) == 2 and calls[1][1] == Reflex(0.0, settings.detected_duration, 0.2)
    assert result["safe_height"] == candidates[seed] == result["seed_safe_height"]
    assert result["safe_height"] >= candidates["learned from seed"]  # seed or better
    assert result["learned_safe_height"] < result["safe_height"]
    assert (result["source"], result["source_candidate"]) == ("seed", seed)
    # the re-run learns where the seed's envelope ends, not at the passive edge
    assert calls[0][0] == pytest.approx(result["passive_safe_height"] + settings.reference_offset)
    assert calls[1][0] == pytest.approx(min(settings.hi, candidates[seed]
                                            + settings.reference_offset))
    row = envelope_table([{"point": GridPoint(930.0, 1000.0, 10.0, "learned").as_dict(),
                           "result": result}])[0]
    assert row["source_candidate"] == seed and row["seed_safe_height_m"] == candidates[seed]
    text = produced_by(row)
    assert text.startswith("the seed pulse (seed theta_r=0.2: onset")
    assert "100 ms, 0.2 rad" in text
    assert f"RLPF's own reflex reached {100 * result['learned_safe_height']:.1f} cm" in text


def test_the_boundary_is_bisected_between_the_grid_stiffnesses(monkeypatch):
    simulated = []

    def settles(config, **_):  # a leg that settles from Kh = 317 N m/rad
        simulated.append(config.transmission.stiffness)
        return config.transmission.stiffness >= 317.0, 0.0

    monkeypatch.setattr(boundary_module, "settles", settles)
    base = sweep_base_config(SweepSettings.quick())
    found = settling_boundary(base, 1000.0, 10.0, unsettled=200.0, settled=450.0)
    assert found.unsettled_kh < 317.0 <= found.settled_kh
    assert found.settled_kh - found.unsettled_kh <= BOUNDARY_TOL
    # the grid's two verdicts are not simulated again: ceil(log2(250 / 10)) drops
    assert found.evaluations == len(simulated) == math.ceil(math.log2(250.0 / BOUNDARY_TOL))
    assert 200.0 not in simulated and 450.0 not in simulated
    assert found.kh == pytest.approx(0.5 * (found.unsettled_kh + found.settled_kh))
    # only an unsettled -> settled pair of neighbours is bisected, per impedance
    rows = [dict(kh=k, kp=kp, kd=10.0, stable=s) for kp in (1000.0, 2000.0)
            for k, s in ((200.0, False), (450.0, True), (930.0, True))]
    rows += [dict(kh=930.0, kp=3000.0, kd=30.0, stable=None)]  # no verdict: skipped
    found = settling_boundaries(rows, base)
    assert [(b.kp, b.grid) for b in found] == [(1000.0, (200.0, 450.0)),
                                                (2000.0, (200.0, 450.0))]
    with pytest.raises(ValueError, match="unsettled"):
        settling_boundary(base, 1000.0, 10.0, unsettled=450.0, settled=200.0)


def test_the_real_leg_stops_settling_between_200_and_450():
    """The compliant gains on the real leg: a coarse bisection (tol 100 N m/rad) finds a
    bracket inside the grid's and both of its ends were simulated with the stated verdicts."""
    base = sweep_base_config(SweepSettings())
    found = settling_boundary(base, 1000.0, 10.0, unsettled=200.0, settled=450.0, tol=100.0)
    assert 200.0 <= found.unsettled_kh < found.settled_kh <= 450.0
    assert found.settled_kh - found.unsettled_kh <= 100.0
    verdicts = dict(found.trace)
    assert all(verdicts[k] for k in verdicts if k <= found.unsettled_kh)  # does not settle
    assert not any(verdicts[k] for k in verdicts if k >= found.settled_kh)


def _row(kh, strategy, safe, stable=True, **extra):
    return {"kh": kh, "kp": 1000.0, "kd": 10.0, "strategy": strategy, "safe_height_m": safe,
            "unsafe_height_m": safe + 0.005, "stable": stable, "safe_at_hi": False,
            "unsafe_at_lo": False, "binding": "", "impedance": "compliant (paper)",
            "flags": "", **extra}


def test_non_settling_points_set_neither_the_scale_nor_the_lines(tmp_path):
    import importlib

    study = importlib.import_module("drake_hopleg.studies.safe_landing_envelope")
    rows = [_row(200.0, "none", 0.246, stable=False), _row(450.0, "none", 0.08),
            _row(930.0, "none", 0.084),
            _row(200.0, "learned", 0.588, stable=False, source="learned"),
            _row(450.0, "learned", 0.42, source="seed", source_candidate="seed theta_r=0.4",
                 learned_safe_height_m=0.384, reflex_t1_s=0.0, reflex_t2_s=0.1,
                 reflex_theta_r_rad=0.4),
            _row(930.0, "learned", 0.265, source="learned", source_candidate="learned")]
    captured = {}
    real_imshow = study.plt.Axes.imshow

    def imshow(ax, grid, **kwargs):
        captured.setdefault("vmax", []).append(kwargs["vmax"])
        return real_imshow(ax, grid, **kwargs)

    study.plt.Axes.imshow = imshow
    try:
        study.plot_heatmaps(rows, tmp_path)
    finally:
        study.plt.Axes.imshow = real_imshow
    assert captured["vmax"] == [42.0, 42.0]  # not the 58.8 cm of a point that does not settle
    lines = {}
    real_plot = study.plt.Axes.plot

    def plot(ax, x, y, *args, **kwargs):
        if kwargs.get("label"):
            lines[kwargs["label"]] = list(x)
        return real_plot(ax, x, y, *args, **kwargs)

    study.plt.Axes.plot = plot
    boundary = dict(kp=1000.0, kd=10.0, unsettled_kh=310.0, settled_kh=318.0, kh=314.0)
    try:
        study.plot_vs_kh(rows, tmp_path, boundaries=[boundary])
    finally:
        study.plt.Axes.plot = real_plot
    trend = [x for label, x in lines.items() if label.startswith(("none", "learned"))]
    assert trend and all(200.0 not in x for x in trend)
    summary = envelope_summary(rows, [], [boundary])
    assert "does not settle: it lies at Kh 310-318 N m/rad for 1000:10" in summary
    assert "a stability boundary rather than an optimum" in summary
    assert "42.0 cm (Kh 450, 1000:10), is the seed pulse (seed theta_r=0.4" in summary
    assert "RLPF's own reflex reached 38.4 cm" in summary
    assert NOT_SETTLING == "does not settle" and "unstable" not in summary
