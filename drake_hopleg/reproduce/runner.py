"""Runs the stages of `hopleg reproduce`, each in its own process: cache, lock, atomic install.

Every stage folder holds ``stage.json`` with a hash of its settings (`stages.stage_settings`).
A stage whose hash matches and whose outputs are present is reused ("cached") unless ``fresh``.
A stage runs into a temporary folder ``DIR/.tmp-<stage>-*`` that replaces the old one only when
it succeeded (`_install`), so a failure, a timeout or Ctrl+C leaves the earlier results intact;
its log goes to ``DIR/logs/<stage>.log`` and its partial outputs to ``DIR/.failed/<stage>/``.
``DIR/.hopleg.lock`` (`results.locked_folder`, shared with learn and sweep) keeps two runs out
of one folder; `recover` puts back what an
interrupted swap left aside.
"""

from __future__ import annotations

import contextlib
import datetime
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drake_hopleg.reproduce.stages import (
    BUILTINS_MODULE,
    STAGE_FILE,
    STAGES,
    Stage,
    output_files,
    read_stage_record,
    reflex_files,
    settings_hash,
    stage_settings,
    study_file,
)
from drake_hopleg.results import (
    LOCK_NAME,
    OutputFolderError,
    atomic_write_json,
    atomic_write_text,
    locked_folder,
    prepare_output_folder,
)

LOCK_FILE = LOCK_NAME
LOG_DIR = "logs"
FAILED_DIR = ".failed"
QUICK_TIMEOUT = 600.0  # s, per stage
FULL_TIMEOUT = 3600.0  # s, per stage
# The folder that holds the drake_hopleg package this process runs (a source checkout or
# site-packages); the stages' processes import the same one.
LIBRARY_ROOT = Path(__file__).resolve().parents[2]


@dataclass
class StageOutcome:
    """What happened to one stage in this call."""

    name: str
    status: str  # ok | cached | failed | missing | earlier | not run
    seconds: float = 0.0  # wall time in this call
    cpu_seconds: float = 0.0  # user + system time of the stage's processes in this call
    note: str = ""
    record: dict[str, Any] = field(default_factory=dict)  # its stage.json (ok, cached, earlier)


class UsageError(ValueError):
    """A bad command-line option or output folder (exit code 2)."""


# ----------------------------------------------------------------------------------------------
# Folders.


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Holds an exclusive lock on DIR for the duration of a run (UsageError if another run
    holds it)."""
    try:
        with locked_folder(out):
            yield
    except OutputFolderError as err:
        raise UsageError(str(err)) from err


def check_out(out: Path) -> Path:
    """Creates DIR if needed and checks that it is a writable folder (else UsageError)."""
    try:
        return prepare_output_folder(out).resolve()
    except OutputFolderError as err:
        raise UsageError(str(err)) from err


def recover(out: Path) -> None:
    """Puts back a stage folder left aside by an interrupted swap; removes stale temporaries."""
    for old in out.glob(".old-*"):
        name = old.name[len(".old-"):].rsplit("-", 1)[0]
        if not (out / name).exists():
            os.replace(old, out / name)
        else:
            shutil.rmtree(old, ignore_errors=True)
    for tmp in out.glob(".tmp-*"):
        shutil.rmtree(tmp, ignore_errors=True)


def _install(tmp: Path, dest: Path) -> None:
    """Moves the finished folder `tmp` to `dest`, replacing an earlier one."""
    old = None
    if dest.exists():
        old = dest.with_name(f".old-{dest.name}-{os.getpid()}")
        os.replace(dest, old)
    os.replace(tmp, dest)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


# ----------------------------------------------------------------------------------------------
# Running.


@dataclass
class _Running:
    stage: Stage
    process: subprocess.Popen
    tmp: Path
    log: Any
    settings: dict[str, Any]
    start: float
    timeout: float
    cpu_seconds: float = 0.0

    def poll(self) -> bool:
        """True when the process has ended (then its exit code and CPU time are set).

        `os.wait4` instead of `Popen.poll` so that the CPU time of the stage (its process and
        the worker processes it waited for) is known: on a shared machine it, not the wall time,
        tells how long the stage takes.
        """
        if self.process.returncode is not None:
            return True
        pid, status, usage = os.wait4(self.process.pid, os.WNOHANG)
        if pid == 0:
            return False
        self.process.returncode = os.waitstatus_to_exitcode(status)
        self.cpu_seconds = usage.ru_utime + usage.ru_stime
        return True

    def kill(self) -> None:
        """Stops the stage's process (only ours, by its pid) and reaps it."""
        if self.process.returncode is None:
            self.process.kill()
            _, status, usage = os.wait4(self.process.pid, 0)
            self.process.returncode = os.waitstatus_to_exitcode(status)
            self.cpu_seconds = usage.ru_utime + usage.ru_stime


def _child_env() -> dict[str, str]:
    """The environment of a stage's process: this process's, with the same drake_hopleg first
    on the path and a headless matplotlib."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(LIBRARY_ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["MPLBACKEND"] = "Agg"
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def stage_command(stage: Stage, *, out: Path, tmp: Path, quick: bool, study_workers: int,
                  studies: Path | None = None) -> list[str]:
    """The command line of a stage's process, writing into `tmp`.

    A study runs as ``python -m drake_hopleg.studies.NAME`` (or ``python DIR/NAME.py`` with
    ``studies``), a built-in as ``python -m drake_hopleg.reproduce.builtins NAME``; both get
    ``--out tmp`` and the stage's arguments, and the exit code of the process is the stage's.
    """
    args = ["--out", str(tmp), *stage.args(quick)]
    if stage.reflex_from is not None and (out / stage.reflex_from).is_dir():
        args += ["--reflex-dir", str(out / stage.reflex_from)]
    for option, source in stage.dirs_from:
        if (out / source).is_dir():
            args += [option, str(out / source)]
    if stage.takes_workers:
        args += ["--workers", str(study_workers)]
    if stage.module is not None:
        if studies is not None:
            return [sys.executable, str(study_file(stage, studies)), *args]
        return [sys.executable, "-m", stage.module, *args]
    command = [sys.executable, "-m", BUILTINS_MODULE, stage.builtin or "", *args]
    if stage.builtin == "playback":
        for case, path in reflex_files(out).items():
            command += ["--reflex-file", f"{case}={path}"]
    return command


def _start(stage: Stage, *, out: Path, studies: Path | None, quick: bool,
           settings: dict[str, Any], study_workers: int) -> _Running:
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{stage.name}-", dir=out))
    command = stage_command(stage, out=out, tmp=tmp, quick=quick, study_workers=study_workers,
                            studies=studies)
    log = open(tmp / "log.txt", "w", encoding="utf-8")  # noqa: SIM115 (closed in _finish)
    log.write(f"$ {' '.join(command)}\n")
    log.flush()
    process = subprocess.Popen(command, cwd=tmp, stdout=log, stderr=subprocess.STDOUT,
                               env=_child_env())
    return _Running(stage=stage, process=process, tmp=tmp, log=log, settings=settings,
                    start=time.perf_counter(), timeout=QUICK_TIMEOUT if quick else FULL_TIMEOUT)


def _finish(run: _Running, out: Path, *, timed_out: bool = False) -> StageOutcome:
    stage, seconds = run.stage, time.perf_counter() - run.start
    run.log.close()
    code = run.process.returncode
    files, unmatched = output_files(stage, run.tmp)
    note = ""
    if timed_out:
        note = f"timed out after {run.timeout:.0f} s"
    elif code != 0:
        note = f"exit code {code}"
    elif unmatched:
        note = "produced no " + ", ".join(unmatched)
    log_text = (run.tmp / "log.txt").read_text(encoding="utf-8", errors="replace")
    atomic_write_text(out / LOG_DIR / f"{stage.name}.log", log_text)
    if note:
        failed = out / FAILED_DIR / stage.name
        shutil.rmtree(failed, ignore_errors=True)
        failed.parent.mkdir(parents=True, exist_ok=True)
        os.replace(run.tmp, failed)
        tail = log_text.strip().splitlines()[-1:] or [""]
        return StageOutcome(stage.name, "failed", seconds, run.cpu_seconds,
                            note=f"{note}; see {LOG_DIR}/{stage.name}.log ({tail[0][:120]})")
    record = dict(stage=stage.name, status="ok", hash=settings_hash(run.settings),
                  settings=run.settings, seconds=round(seconds, 3),
                  cpu_seconds=round(run.cpu_seconds, 3), outputs=files,
                  finished=datetime.datetime.now().astimezone().isoformat(timespec="seconds"))
    atomic_write_json(run.tmp / STAGE_FILE, record)
    _install(run.tmp, out / stage.name)
    shutil.rmtree(out / FAILED_DIR / stage.name, ignore_errors=True)
    return StageOutcome(stage.name, "ok", seconds, run.cpu_seconds, record=record)


def _cached(stage: Stage, out: Path, settings: dict[str, Any]) -> dict[str, Any] | None:
    folder = out / stage.name
    record = read_stage_record(folder)
    if not record or record.get("status") != "ok" or record.get("hash") != settings_hash(
            settings):
        return None
    _, unmatched = output_files(stage, folder)
    return None if unmatched else record


def run_stages(selected: Sequence[Stage], *, out: Path, quick: bool, fresh: bool, workers: int,
               studies: Path | None = None, progress: bool = True) -> dict[str, StageOutcome]:
    """Runs (or reuses) the selected stages, at most `workers` at once, respecting `after`.

    Args:
        selected: the stages to run, in any order (heavier ones start first).
        out: the output folder (checked by `check_out`, held with `locked`).
        quick: run every stage in its short mode.
        fresh: recompute even when the cached results match.
        workers: stages running at once.
        studies: a folder of study files (``NAME.py``) that replaces the installed
            ``drake_hopleg.studies`` modules; None: run the modules.
        progress: show a progress bar (when stderr is a terminal).
    Returns:
        {stage name: outcome} of the selected stages.
    """
    from tqdm import tqdm

    outcomes: dict[str, StageOutcome] = {}
    pending = sorted(selected, key=lambda stage: -stage.weight)  # heavy stages first
    running: list[_Running] = []
    names = {stage.name for stage in selected}
    study_workers = max(1, (os.cpu_count() or 1) // workers)
    # disable=None: no bar when stderr is not a terminal (the per-stage lines still print).
    bar = tqdm(total=len(selected), desc="reproduce", unit="stage",
               disable=None if progress else True, file=sys.stderr, dynamic_ncols=True)
    last_refresh = 0.0

    def done(outcome: StageOutcome) -> None:
        outcomes[outcome.name] = outcome
        bar.update(1)
        bar.write(f"  {outcome.name:<22} {outcome.status:<8} {outcome.seconds:7.1f} s wall "
                  f"{outcome.cpu_seconds:7.1f} s cpu"
                  + (f"  {outcome.note}" if outcome.note else ""), file=sys.stderr)

    try:
        while pending or running:
            for stage in list(pending):
                if len(running) >= workers:
                    break
                if any(dep in names and dep not in outcomes for dep in stage.after):
                    continue
                pending.remove(stage)
                start = time.perf_counter()
                if stage.module is not None and study_file(stage, studies) is None:
                    where = (f"{studies}/{stage.study_name}.py" if studies is not None
                             else f"module {stage.module}")
                    done(StageOutcome(stage.name, "missing", note=f"{where} does not exist"))
                    continue
                settings = stage_settings(stage, quick=quick, out=out, studies=studies)
                record = None if fresh else _cached(stage, out, settings)
                if record is not None:
                    done(StageOutcome(stage.name, "cached", time.perf_counter() - start,
                                      note=f"computed in {record.get('seconds', 0):.1f} s on "
                                      f"{record.get('finished', '?')}", record=record))
                    continue
                running.append(_start(stage, out=out, studies=studies, quick=quick,
                                      settings=settings, study_workers=study_workers))
            if running and time.perf_counter() - last_refresh > 1.0:
                last_refresh = time.perf_counter()
                bar.set_postfix_str("running " + ", ".join(
                    f"{r.stage.name} {last_refresh - r.start:.0f}s" for r in running))
            for run in list(running):
                timed_out = time.perf_counter() - run.start > run.timeout
                if timed_out:
                    run.kill()
                if run.poll():
                    running.remove(run)
                    done(_finish(run, out, timed_out=timed_out))
            if running:
                time.sleep(0.2)
    finally:
        for run in running:  # interrupted: stop our own children, keep the earlier results
            run.kill()
            run.log.close()
            shutil.rmtree(run.tmp, ignore_errors=True)
        bar.close()
    return outcomes




def complete_outcomes(outcomes: dict[str, StageOutcome], out: Path) -> dict[str, StageOutcome]:
    """Every stage of `STAGES`: the outcomes of this call, and for the others (and the failed
    ones) the results of an earlier call in `out`, if any."""
    for stage in STAGES:
        outcome = outcomes.get(stage.name)
        if outcome is not None and outcome.status == "failed":
            record = read_stage_record(out / stage.name)
            if record and record.get("status") == "ok":
                outcome.record = record
                outcome.note += "; the report shows the earlier results"
        if stage.name not in outcomes:
            record = read_stage_record(out / stage.name)
            if record and record.get("status") == "ok":
                outcomes[stage.name] = StageOutcome(
                    stage.name, "earlier",
                    note=f"{record.get('settings', {}).get('mode', '?')} run of "
                    f"{record.get('finished', '?')}", record=record)
            else:
                outcomes[stage.name] = StageOutcome(stage.name, "not run",
                                                    note=stage.opt_in_note)
    return outcomes
