"""The claims table written out: claims.csv, claims.md and claims.json (`write_claims`), and
the few sentences of summary.md (`claims_summary`).

The CSV has one line per `ClaimRow` (columns `CLAIM_COLUMNS`); the Markdown is the same table for
people: the paper's substantive claims with their verdict counts, then the free-fall checks in a
section of their own with their own counts; the JSON keeps every row's kind and the numbers
behind every value (`ClaimRow.data`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

from drake_hopleg.claims.evidence import BEST, DETECTED, CaseEvidence
from drake_hopleg.claims.stats import CONFIDENCE, PRACTICAL_REDUCTION, Spread
from drake_hopleg.claims.verdicts import (
    CLAIM,
    FREE_FALL_CHECK,
    MARGINAL,
    MARGINAL_BAND,
    NOT_STATED,
    VERDICTS,
    ClaimRow,
)
from drake_hopleg.results import (
    atomic_write_json,
    atomic_write_text,
    csv_text,
    json_clean,
    write_table_csv,
)
from drake_hopleg.trial.safety import drive_label

CLAIM_COLUMNS = ("claim_id", "section", "claim", "quantity", "paper", "value", "verdict",
                 "qualifier", "margin", "reason")
DEFAULT_TITLE = "Claims of the paper"


MARGINAL_TEXT = (
    f"{MARGINAL}: a verdict that flips when its threshold (a practical reduction, a "
    f"tolerance: chosen here, not by the paper) moves within +/- {100 * MARGINAL_BAND:.0f} % of "
    "itself; the margin column gives the nearest flip and the verdicts at 0.5x and 1.5x the "
    "threshold, and a marginal row's reason says what the conclusion rests on instead.")


def _table(rows: Sequence[ClaimRow]) -> list[dict[str, object]]:
    return [dataclasses.asdict(row) for row in rows]


def claims_csv_text(rows: Sequence[ClaimRow]) -> str:
    """The claims table as CSV text (columns `CLAIM_COLUMNS`)."""
    return csv_text(_table(rows), CLAIM_COLUMNS)


def _counts(rows: Sequence[ClaimRow]) -> str:
    return ", ".join(f"{v}: {sum(r.verdict == v for r in rows)}" for v in VERDICTS)


def claims_markdown(rows: Sequence[ClaimRow], *, title: str = DEFAULT_TITLE,
                    note: str = "") -> str:
    """The claims table as Markdown, with the count of each verdict; the free-fall checks (if
    any) follow in a section of their own, counted apart.  `note` (e.g. the grading rule) is
    printed under the title."""
    def cell(text: str) -> str:
        return str(text).replace("|", "\\|").replace("\n", " ")

    def table(selected: Sequence[ClaimRow], prefix: str = "") -> list[str]:
        lines = ["| # | paper (section) | measured here | paper says | value here | verdict | "
                 "margin (threshold, sensitivity) | reason |",
                 "|---|---|---|---|---|---|---|---|"]
        for i, row in enumerate(selected, 1):
            verdict = f"**{row.verdict}**" + (f" ({cell(row.qualifier)})" if row.qualifier
                                               else "")
            lines.append(f"| {prefix}{i} | \"{cell(row.claim)}\" ({row.section}) | "
                         f"{cell(row.quantity)} | {cell(row.paper)} | {cell(row.value)} | "
                         f"{verdict} | {cell(row.margin) or '-'} | {cell(row.reason)} |")
        return lines

    claims = [r for r in rows if r.kind == CLAIM]
    checks = [r for r in rows if r.kind == FREE_FALL_CHECK]
    lines = [f"# {title}", ""]
    if note:
        lines += [note, ""]
    lines += [MARGINAL_TEXT, ""]
    if checks:
        lines += ["## The paper's claims", ""]
    lines += table(claims)
    if checks:
        lines += ["", f"Claims: {_counts(claims)}", "", "## Free-fall checks", "",
                  "The model's touchdown, its flight simulated from release, against the "
                  "closed form t = sqrt(2 h / g) the paper uses to predict the impact: "
                  "arithmetic more than a claim, so counted apart. "
                  f"\"{NOT_STATED}\" marks a number the paper does not give.", ""]
        lines += table(checks, "F")
        lines += ["", f"Free-fall checks: {_counts(checks)}"]
    else:
        lines += ["", _counts(claims)]
    return "\n".join(lines) + "\n"


def write_claims(out_dir: str | Path, rows: Sequence[ClaimRow], *,
                 title: str = DEFAULT_TITLE, note: str = "") -> dict[str, Path]:
    """Writes claims.csv, claims.md and claims.json (with the numbers behind each value) into
    `out_dir`, atomically; returns their paths by kind ("csv", "md", "json")."""
    out = Path(out_dir)
    paths = dict(csv=out / "claims.csv", md=out / "claims.md", json=out / "claims.json")
    table = _table(rows)
    write_table_csv(paths["csv"], table, CLAIM_COLUMNS)
    atomic_write_text(paths["md"], claims_markdown(rows, title=title, note=note))
    atomic_write_json(paths["json"], json_clean(table))
    return paths


def claims_summary(rows: Sequence[ClaimRow], compliant: CaseEvidence, rigid: CaseEvidence, *,
                   trials: int, significant: float = PRACTICAL_REDUCTION) -> str:
    """summary.md: the verdict counts and the key numbers over seeds, in a few sentences."""
    claims = [r for r in rows if r.kind == CLAIM]
    checks = [r for r in rows if r.kind == FREE_FALL_CHECK]
    n = len(compliant.seed_runs(BEST))

    def tau(e: CaseEvidence, kind: str) -> str:
        return Spread.of(e.taus(kind)).text(1.0, ".0f", " N m")

    def red(e: CaseEvidence, kind: str) -> str:
        return Spread.of(e.reductions(kind)).text(100.0, ".0f", "%")

    pct = f"{100 * CONFIDENCE:.0f}%"
    sentences = [
        f"Every run's drive: {drive_label(compliant.config).removeprefix('drive: ')} (the "
        f"drive rule of drake_hopleg.trial.safety).",
        f"Of the paper's {len(claims)} substantive claims this model gives {_counts(claims)}; "
        f"the {len(checks)} free-fall checks, counted apart, give {_counts(checks)}"
        + (f" ({MARGINAL}: {', '.join(r.claim_id for r in rows if r.verdict == MARGINAL)}, "
           f"verdicts that flip within +/- {100 * MARGINAL_BAND:.0f} % of their threshold)"
           if any(r.verdict == MARGINAL for r in rows) else "") + ".",
        f"Each case was learned with {n} seed{'s' if n != 1 else ''} of {trials} RLPF trials "
        f"per reflex kind; "
        f"values are the median over seeds, its {pct} bootstrap interval in brackets and the "
        f"interquartile range, and a reduction counts as helping when the interval's lower end "
        f"exceeds {100 * significant:.0f}%.",
        f"With the best timed reflex tau* is {tau(compliant, BEST)} for the compliant leg "
        f"(no reflex {compliant.no_reflex.peak_link_torque:.0f} N m) and {tau(rigid, BEST)} for "
        f"the rigid one (no reflex {rigid.no_reflex.peak_link_torque:.0f} N m).",
        f"Without prediction (the reflex started by the detected impact, "
        f"{compliant.detected_trigger} sensor) tau* falls by {red(compliant, DETECTED)} on the "
        f"compliant leg and by {red(rigid, DETECTED)} on the rigid one, against "
        f"{red(rigid, BEST)} for the rigid leg's timed reflex.",
    ]
    return "# Claims: summary\n\n" + " ".join(sentences) + "\n"
