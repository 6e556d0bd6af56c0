"""Running a cohort study: one job per trial (convert, validate, sweep, optimize), cached by
input hash, serial or on Dask, into one tidy table (io/tables.write_study_table)."""

from __future__ import annotations

import json
import logging
import math
import os
import time
import traceback
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ...core.errors import ConfigError, DataError
from ...io.segments import resample_frames
from ...io.tables import write_study_table
from .manifest import Manifest, TrialSpec, _optimize_setup
from .provenance import _sources, code_version, input_hash

log = logging.getLogger("loadcarriage.study")

#: Columns every row has, first, in this order (the rest follow sorted by task).
BASE_COLUMNS: tuple[str, ...] = (
    "study", "trial", "variant_of", "variant", "task", "status", "error", "pack_mass_kg",
    "label", "k", "zeta", "body_mass_kg", "rate_hz", "frames", "sources", "params",
    "input_hash", "code_version", "git_commit")



# ----------------------------------------------------------------------------- one trial
@dataclass
class TrialJob:
    """Everything one worker needs for one trial (picklable)."""

    spec: TrialSpec
    manifest: Manifest
    sources: dict
    input_hash: str
    code: tuple[str, str]
    bag_dir: str | None = None          # write the converted bag here (write_bags)


def _row(job: TrialJob, task: str, **kw) -> dict[str, Any]:
    s = job.spec
    r = {"study": job.manifest.study, "trial": s.id, "variant_of": s.variant_of or "",
         "variant": s.variant, "task": task, "status": "ok", "error": "",
         "sources": json.dumps(job.sources, sort_keys=True), "input_hash": job.input_hash,
         "code_version": job.code[0], "git_commit": job.code[1]}
    r.update(kw)
    return r


def run_trial(job: TrialJob) -> dict[str, Any]:
    """All tasks of one trial; returns {"rows": [...], "log": [...]} and never raises: a
    failure becomes a row with status 'failed' and its reason (the traceback goes to the log)."""
    t0 = time.perf_counter()
    logs: list[str] = []
    rows: list[dict[str, Any]] = []
    stage = "convert"
    try:
        _run_trial(job, rows)
    except Exception as exc:                          # noqa: BLE001 - reported, never fatal
        stage = getattr(exc, "_study_stage", stage)
        msg = f"{type(exc).__name__}: {exc}" if not isinstance(exc, (ConfigError, DataError)) \
            else str(exc)
        rows.append(_row(job, stage, status="failed", error=msg))
        logs.append(f"trial {job.spec.id}: {stage} failed: {msg}\n" + traceback.format_exc())
    return {"rows": rows, "log": logs, "wall_s": time.perf_counter() - t0,
            "worker_pid": os.getpid()}


def _staged(stage):
    def deco(fn):
        def inner(*a, **k):
            try:
                return fn(*a, **k)
            except Exception as exc:                  # noqa: BLE001
                if not hasattr(exc, "_study_stage"):
                    try:
                        exc._study_stage = stage
                    except AttributeError:
                        pass
                raise
        return inner
    return deco


def _run_trial(job: TrialJob, rows: list) -> list[dict[str, Any]]:
    """The tasks of one trial, appending their rows to ``rows`` as they finish (so a later
    task's failure keeps the earlier rows)."""
    from dataclasses import replace
    from .. import sweep
    from ...core.pack import PackModel
    from ...core.pipeline import load_config
    from ...core.kinematics import estimate_rate

    s, man = job.spec, job.manifest

    @_staged("convert")
    def load():
        trial = None
        if s.bag:
            frames, _, _, mass = sweep.load_inputs(s.bag, body_mass=s.mass)
            src = "bag" if s.mass is None else "given"
        else:
            from ...io.trial import load_trial
            trial = load_trial(s.markers, s.marker_map, static=s.static, mass=s.mass)
            frames, mass, src = trial.frames, trial.body_mass, trial.mass_source
        if s.scale_mass is not None:
            mass, src = mass * s.scale_mass, f"{src} x {s.scale_mass:g}"
        if s.resample_hz is not None:
            frames = resample_frames(frames, s.resample_hz)
        return trial, frames, float(mass), src

    trial, frames, mass, msrc = load()
    rate = float(estimate_rate(frames.t))
    common = {"body_mass_kg": mass, "rate_hz": rate, "frames": float(len(frames))}
    if "convert" in man.tasks:
        extra = {}
        if job.bag_dir is not None:
            extra["bag"] = _write_bag(job, trial, frames, mass, msrc)
        rows.append(_row(job, "convert", **common, **extra, mass_source=msrc,
                         duration_s=float(frames.t[-1] - frames.t[0]),
                         params=json.dumps({"mass": s.mass, "scale_mass": s.scale_mass,
                                            "resample_hz": s.resample_hz})))
    if "validate" in man.tasks:
        rows.append(_validate(job, trial, frames, mass, common))
    need = [t for t in ("sweep", "optimize") if t in man.tasks]
    if not need:
        return rows

    @_staged(need[0])
    def prepare():
        cfg = load_config(man.pipeline_config, body_mass=mass, pack=None).with_lag(None)
        base = PackModel.from_yaml(man.pack_config) if man.pack_config else PackModel.default()
        return sweep.prepare_trial(frames, cfg), base

    prep, base = prepare()
    common["cycle_start_s"] = float(prep.states.t[prep.cycle[0]])
    common["cycle_end_s"] = float(prep.states.t[prep.cycle[1]])
    if "sweep" in man.tasks:
        rows.extend(_sweep(job, prep, base, common))
    if "optimize" in man.tasks:
        rows.extend(_optimize(job, prep, base, common))
    return rows


@_staged("convert")
def _write_bag(job, trial, frames, mass, msrc) -> str:
    """The trial's segments (variant applied) as a rosbag2 bag ``bags/<id>`` (io/bag.py), with
    the provenance a converted bag carries (io/trial BAG_KEYS): usable by ``run --bag``."""
    from ...io.bag import write_segment_bag
    from ...io.trial import bag_custom_data, trial_custom_data
    from ...core.kinematics import estimate_rate
    s = job.spec
    cmd = f"loadcarriage study {Path(job.manifest.path).name} (trial {s.id})"
    custom = (trial_custom_data(trial, cmd) if trial is not None
              else dict(bag_custom_data(s.bag), **{"loadcarriage.command": cmd}))
    custom.update({"loadcarriage.body_mass_kg": repr(float(mass)),
                   "loadcarriage.mass_source": msrc,
                   "loadcarriage.rate_hz": repr(float(estimate_rate(frames.t))),
                   "loadcarriage.frames": str(len(frames))})
    if s.variant:
        custom["loadcarriage.variant"] = s.variant
    out = Path(job.bag_dir) / s.id
    write_segment_bag(frames, out, overwrite=True, custom_data=custom)
    return f"bags/{s.id}"                # relative to the study's output folder


@_staged("validate")
def _validate(job, trial, frames, mass, common):
    from ...io.plates import measured_plates
    from ...core.pipeline import load_config
    from ..validation import validate_trial
    s = job.spec
    if trial is None or (s.grf is None and trial.plates is None):
        return _row(job, "validate", status="skipped", **common,
                    error="no force plates for this trial (a bag, or markers without grf/plates)")
    if s.scale_mass is not None:
        return _row(job, "validate", status="skipped", **common,
                    error="the measured plates belong to the real body mass, not the scaled one")
    plates = measured_plates(trial, s.grf)
    cfg = load_config(job.manifest.pipeline_config, body_mass=mass, pack=None)
    val = validate_trial(frames, cfg, plates)
    sm = val.summary
    out = {"val_frames": float(sm["frames"])}
    for part in ("total", "right", "left"):
        for comp in ("vertical", "ap"):
            out[f"val_{part}_{comp}_r"] = float(sm[part][comp]["r"])
            out[f"val_{part}_{comp}_rmse_bw_pct"] = float(sm[part][comp]["rmse_bw_pct"])
    return _row(job, "validate", **common, **out,
                params=json.dumps({"grf": Path(s.grf).name if s.grf else "plates of the C3D"}))


@_staged("sweep")
def _sweep(job, prep, base, common):
    import warnings
    from .. import sweep
    from ..optimize import trial_metrics
    rows = []
    sets = [sweep.SuspensionSet(None, None, 0.0, (), "unloaded")]
    for m in job.manifest.pack_masses:
        for k, z in job.manifest.suspensions:
            sweep.check_set_values(k, z, m)
            sets.append(sweep.SuspensionSet(k, z, m, (), "condition"))
    for spec in sets:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = sweep.evaluate(prep, spec.pack_model(base))
        r = sweep.summary_row(prep, res, spec)
        if spec.loaded:
            r.update(trial_metrics(prep, res))
        r.pop("role", None)
        r["params"] = json.dumps({"k": spec.k, "zeta": spec.zeta, "pack_mass": spec.mass,
                                  "K0": base.K0})
        rows.append(_row(job, "sweep", **{**common, **r}))
    return rows


@_staged("optimize")
def _optimize(job, prep, base, common):
    from .. import optimize as O
    space, objective, cons, kw = _optimize_setup(job.manifest.optimize, "optimize")
    rows = []
    for m in job.manifest.pack_masses:
        ev = O.TrialEvaluator(prep, base, m)
        res = O.optimize_design(ev, space, objective, cons, popsize=kw["popsize"],
                                maxiter=kw["maxiter"], tol=kw["tol"], seed=kw["seed"], workers=1)
        obj = res.problem.objective
        params = json.dumps({"objective": obj.name, "bounds": space.text(),
                             "constraints": cons.as_dict(), "pack_mass": m, **kw})
        out: dict[str, Any] = {"pack_mass_kg": m, "objective": obj.name,
                               "evaluations": float(res.result.n_eval),
                               "generations": float(res.result.generations), "params": params}
        b = res.result.best
        if b is None:
            rows.append(_row(job, "optimize", status="infeasible", **{**common, **out},
                             error="no feasible design in the box"))
            continue
        pk = res.pack
        out.update({f"opt_{n}": v for n, v in space.params(b.x).items()})
        out.update(label="optimum", k=pk.k, zeta=pk.zeta, f_n_hz=pk.natural_frequency,
                   objective_value=obj(b.metrics), **b.metrics)
        if res.grid_best is not None:
            g = obj(res.grid_best.metrics)
            out.update(grid_best_value=g, improvement_vs_grid=(g - obj(b.metrics)) / g)
        out.pop("converged", None)
        rows.append(_row(job, "optimize", **{**common, **out}))
    return rows


# ----------------------------------------------------------------------------- the study
@dataclass
class StudyResult:
    rows: list[dict[str, Any]]
    columns: list[str]
    computed: list[str]
    cached: list[str]
    failed: list[str]
    wall_s: float
    mode: str
    paths: list = field(default_factory=list)


def _progress(done: int, total: int, cached: int, failed: int, t0: float, stream) -> None:
    if stream is None:
        return
    w = 30
    fill = int(w * done / total) if total else w
    stream.write(f"\rstudy: [{'#' * fill}{'.' * (w - fill)}] {done}/{total} trials "
                 f"({cached} unchanged, {failed} failed) {time.perf_counter() - t0:.0f} s")
    if done == total:
        stream.write("\n")
    stream.flush()


def run_study(man: Manifest, output, *, workers: int = 2, scheduler: str | None = None,
              client=None, force: bool = False, progress=None) -> StudyResult:
    """Run every trial of ``man`` (module docstring) and write OUTPUT/study.{parquet,csv,json},
    study.log and the per-trial cache. ``workers=0`` = serial in this process; otherwise a local
    Dask cluster of that many worker processes, or the scheduler at ``scheduler``, or the given
    ``client`` (distributed.Client). ``force`` recomputes unchanged trials. ``progress``: a text
    stream for the progress bar (None = none)."""
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    cache = out / "cache"
    cache.mkdir(exist_ok=True)
    handler = logging.FileHandler(out / "study.log", mode="a")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    t0 = time.perf_counter()
    try:
        code = code_version()
        log.info("study %s: %d trials, tasks %s, code %s %s", man.study, len(man.trials),
                 ",".join(man.tasks), code[0], code[1])
        results: dict[str, dict] = {}
        jobs: list[TrialJob] = []
        cached, failed = [], []
        for spec in man.trials:
            try:
                src = _sources(spec)
            except (DataError, OSError) as exc:
                results[spec.id] = {"rows": [_row(TrialJob(spec, man, {}, "", code), "convert",
                                                  status="failed", error=str(exc))], "log": []}
                failed.append(spec.id)
                log.error("trial %s: failed: %s", spec.id, exc)
                continue
            h = input_hash(spec, man, src, code)
            cf = cache / f"{spec.id}-{h[:16]}.json"
            bag_dir = str(out / "bags") if man.write_bags and "convert" in man.tasks else None
            if cf.exists() and not force and (bag_dir is None or (Path(bag_dir) / spec.id).is_dir()):
                results[spec.id] = json.loads(cf.read_text())
                cached.append(spec.id)
                log.info("trial %s: unchanged (input hash %s), rows from %s", spec.id, h[:16], cf)
                continue
            jobs.append(TrialJob(spec, man, src, h, code, bag_dir))
        total = len(man.trials)
        done = total - len(jobs)
        _progress(done, total, len(cached), len(failed), t0, progress)
        mode = "serial"
        if jobs:
            if workers == 0 and scheduler is None and client is None:
                for job in jobs:
                    results[job.spec.id] = run_trial(job)
                    done += 1
                    _after(job, results[job.spec.id], cache, failed)
                    _progress(done, total, len(cached), len(failed), t0, progress)
            else:
                mode = _run_dask(jobs, results, cache, failed, workers=workers,
                                 scheduler=scheduler, client=client,
                                 tick=lambda: _progress(len(results), total, len(cached),
                                                        len(failed), t0, progress))
        rows = [r for spec in man.trials for r in results[spec.id]["rows"]]
        columns = table_columns(rows)
        res = StudyResult(rows=rows, columns=columns, computed=[j.spec.id for j in jobs],
                          cached=cached, failed=sorted(set(failed)),
                          wall_s=time.perf_counter() - t0, mode=mode)
        res.paths = write_study_table(rows, columns, out)
        summary = {"study": man.study, "manifest": man.path, "trials": total,
                   "computed": res.computed, "unchanged": cached, "failed": res.failed,
                   "rows": len(rows), "wall_s": res.wall_s, "mode": mode,
                   "code_version": code[0], "git_commit": code[1],
                   "trial_wall_s": {k: v.get("wall_s") for k, v in results.items()},
                   "trial_worker_pid": {k: v.get("worker_pid") for k, v in results.items()
                                        if k in res.computed}}
        (out / "study.json").write_text(json.dumps(summary, indent=1) + "\n")
        log.info("study %s: %d rows, %d computed, %d unchanged, %d failed, %.1f s (%s)",
                 man.study, len(rows), len(jobs), len(cached), len(res.failed), res.wall_s, mode)
        return res
    finally:
        log.removeHandler(handler)
        handler.close()


def _after(job: TrialJob, result: dict, cache: Path, failed: list) -> None:
    for line in result.get("log", []):
        log.error(line.rstrip())
    bad = [r for r in result["rows"] if r["status"] == "failed"]
    if bad:
        failed.append(job.spec.id)
        return
    cf = cache / f"{job.spec.id}-{job.input_hash[:16]}.json"
    tmp = cf.with_suffix(".tmp")
    tmp.write_text(json.dumps({"rows": result["rows"], "log": [], "wall_s": result.get("wall_s")}))
    tmp.replace(cf)
    log.info("trial %s: %d rows in %.2f s (worker pid %s)", job.spec.id, len(result["rows"]),
             result.get("wall_s", math.nan), result.get("worker_pid"))


def _run_dask(jobs, results, cache, failed, *, workers, scheduler, client, tick) -> str:
    from distributed import Client, LocalCluster, as_completed
    own_cluster = own_client = None
    if client is None:
        if scheduler is not None:
            try:
                client = own_client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise ConfigError(f"--scheduler {scheduler}: cannot reach the Dask scheduler "
                                  f"({type(exc).__name__}: {exc})") from None
            mode = f"dask scheduler {scheduler}"
        else:
            own_cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1,
                                       processes=True, dashboard_address=None,
                                       silence_logs=logging.ERROR)
            client = own_client = Client(own_cluster)
            mode = f"dask local cluster, {max(1, workers)} workers"
    else:
        mode = f"dask client {client.scheduler.address}"
    try:
        futs = {}
        for job in jobs:
            # a fresh key per submission: a re-run with --force must really run again
            f = client.submit(run_trial, job, pure=False,
                              key=f"trial-{job.spec.id}-{job.input_hash[:12]}-{uuid.uuid4().hex[:8]}")
            futs[f] = job
        for f in as_completed(list(futs)):
            job = futs[f]
            try:
                res = f.result()
            except Exception as exc:                  # noqa: BLE001 - e.g. KilledWorker
                res = {"rows": [_row(job, job.manifest.tasks[0], status="failed",
                                     error=f"{type(exc).__name__}: {exc}")],
                       "log": [f"trial {job.spec.id}: the Dask task failed: {exc!r}"]}
            results[job.spec.id] = res
            _after(job, res, cache, failed)
            tick()
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
    return mode


# ----------------------------------------------------------------------------- the table
def table_columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """BASE_COLUMNS, then every other key in first-seen order."""
    cols = list(BASE_COLUMNS)
    seen = set(cols)
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    return cols


__all__ = ["BASE_COLUMNS", "TrialJob", "run_trial", "run_study", "StudyResult", "resample_frames",
           "table_columns"]
