#!/usr/bin/env python3
"""Core benchmarks (no ROS): batch throughput, inverse dynamics against Pinocchio's RNEA, and the
streaming pipeline's per-frame cost.

    .venv/bin/python bench/bench_core.py [--out bench/_parts/core.json] [--batch-frames 100000]

1. Batch throughput: ``run_batch`` (screening, gap fill + Butterworth + derivatives, gait events,
   pack RK4, inverse dynamics, MEE) on the bundled trial's first gait cycle looped to
   >= --batch-frames frames, zero-phase and fixed-lag (config default lag), frames per second,
   median of --batch-repeats alternated runs after one untimed warm-up run of each flavour on
   --batch-warmup-frames frames (the process's first call loads the kernels from numba's
   cache). Targets (issue 17): >= 100 000 zero-phase, >= 50 000 fixed-lag.
2. Inverse dynamics alone per frame, next to Pinocchio's RNEA on the same 13-segment planar
   model (planar floating base at the pelvis + 12 revolute joints, masses / COMs / inertias of
   the same BodyModel, the trial's geometry, our ground forces and the pack wrench as external
   forces), alternated in one run, medians of --repeats. Ours is timed both as the batch call
   over all frames (per frame = time / N) and as the streaming call (N = 1 per call).
   Target: within 3x of Pinocchio per frame.
3. Streaming compute: ``StreamingPipeline.step`` per frame on the trial resampled to 120 Hz
   and looped, µs p50 / p99 / max (target p50 <= 100 µs), and the mean per stage (timers
   around each stage call of one pipeline, ``streaming.stages``).
Where a target is missed, a cProfile of the stage goes into the JSON (``profile``).
"""

from __future__ import annotations

import argparse
import gc
import math
import time

import numpy as np

import _util as U


# ----------------------------------------------------------------------------- batch
def batch_throughput(frames, cfg, n_frames: int, repeats: int, warmup_frames: int = 2000
                     ) -> dict:
    """frames/s of ``run_batch`` on the trial looped to >= n_frames, zero-phase and fixed lag
    alternated ``repeats`` times (median reported). Before the timed runs each flavour runs
    once, untimed, on the trial looped to ``warmup_frames`` (0: no warm-up): that first call in
    a process loads the compiled kernels from numba's cache and does the lazy imports (tens to
    hundreds of ms, once per process, not per frame); its time is reported as ``warmup_s``."""
    from loadcarriage_ros.core.pipeline import run_batch
    lf = U.looped(frames, cfg, n_frames)
    out = {"frames": len(lf), "lag_frames_fixed": cfg.lag_frames, "rate_hz": frames.rate,
           "zero_phase_fps": [], "fixed_lag_fps": [], "warmup_frames": 0, "warmup_s": {}}
    if warmup_frames > 0:
        wf = U.looped(frames, cfg, warmup_frames)
        out["warmup_frames"] = len(wf)
        for key, lag in (("zero_phase", None), ("fixed_lag", cfg.lag_frames)):
            t0 = time.perf_counter()
            run_batch(wf, cfg.with_lag(lag))
            out["warmup_s"][key] = time.perf_counter() - t0
    for _ in range(repeats):       # alternate the two flavours
        for key, lag in (("zero_phase_fps", None), ("fixed_lag_fps", cfg.lag_frames)):
            gc.collect()
            t0 = time.perf_counter()
            res = run_batch(lf, cfg.with_lag(lag))
            dt = time.perf_counter() - t0
            if len(res.id) != len(lf):
                raise RuntimeError("run_batch returned a different number of frames")
            out[key].append(len(lf) / dt)
    out["zero_phase_fps_median"] = U.median(out["zero_phase_fps"])
    out["fixed_lag_fps_median"] = U.median(out["fixed_lag_fps"])
    return out


def batch_profile(frames, cfg, n_frames: int) -> dict:
    """cProfile of one ``run_batch`` per flavour on the trial looped to n_frames, each after an
    untimed run of the same call (kernels loaded, allocator warm: the steady state the
    throughput figure measures)."""
    from loadcarriage_ros.core.pipeline import run_batch
    lf = U.looped(frames, cfg, n_frames)
    out = {"frames": len(lf)}
    for key, c in (("zero_phase", cfg.with_lag(None)), ("fixed_lag", cfg)):
        run_batch(lf, c)
        out[key] = U.profile_top(lambda: run_batch(lf, c), n=16)
    return out


# ----------------------------------------------------------------------------- Pinocchio
def _rot2(th):
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s], [s, c]])


def _joint_point(st, n, joint, rb):
    _, ip, ic, at = joint
    seg, end = at.split(".")
    i = ic if seg == "child" else ip
    return (st.proximal if end == "proximal" else st.distal)[n, i]


def pinocchio_model(body, st, n0: int = 0):
    """Planar 13-segment Pinocchio model with frame n0's geometry (bench's own builder).

    Body frames: origin at each segment's proximal-side joint (the pelvis: its proximal
    endpoint), x axis along the segment; joint placements in the parent's frame; inertia of each
    segment = BodyModel mass, lumped COM, I = inertia_coef * L^2 about the COM.
    """
    import pinocchio as pin
    rb = body.resolve(st.names)
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, -9.81, 0.0, 0.0, 0.0, 0.0]))
    th = st.angle[n0]
    joint_of = {j[2]: j for j in rb.joints}
    origin = {rb.root: st.proximal[n0, rb.root]}
    jid = {}

    def add(i, parent_jid, placement, joint_model):
        L2 = float(np.sum((st.distal[n0, i] - st.proximal[n0, i]) ** 2))
        lever = _rot2(th[i]).T @ (st.com[n0, i] - origin[i])
        izz = float(rb.inertia_coef[i]) * L2
        j = model.addJoint(parent_jid, joint_model, placement, st.names[i])
        model.appendBodyToJoint(j, pin.Inertia(float(rb.mass[i]), np.r_[lever, 0.0],
                                               np.diag([izz, izz, izz])), pin.SE3.Identity())
        jid[i] = j

    add(rb.root, 0, pin.SE3.Identity(), pin.JointModelPlanar())
    for i in reversed(rb.order):             # root first, parents before children
        if i == rb.root:
            continue
        joint = joint_of[i]
        ip = joint[1]
        origin[i] = _joint_point(st, n0, joint, rb)
        loc = _rot2(th[ip]).T @ (origin[i] - origin[ip])
        add(i, jid[ip], pin.SE3(np.eye(3), np.array([loc[0], loc[1], 0.0])),
            pin.JointModelRZ())
    return model, jid, rb, origin


def pinocchio_inputs(model, jid, rb, st, res, pack):
    """q, v, a per frame and the external forces (ground on the feet at the ankles, pack on the
    trunk) as pin.Force lists, all built before timing."""
    import pinocchio as pin
    N = len(st)
    q = np.zeros((N, model.nq))
    v = np.zeros((N, model.nv))
    a = np.zeros((N, model.nv))
    r0 = rb.root
    jb = model.joints[jid[r0]]
    for n in range(N):
        th = st.angle[n, r0]
        o = st.proximal[n, r0]
        R = _rot2(th)
        r = st.com[n, r0] - o
        w, al = st.omega[n, r0], st.alpha[n, r0]
        perp = np.array([-r[1], r[0]])
        vo = st.com_vel[n, r0] - w * perp
        ao = st.com_acc[n, r0] - al * perp + w ** 2 * r
        vb = R.T @ vo
        ab = R.T @ ao - w * np.array([-vb[1], vb[0]])
        q[n, jb.idx_q:jb.idx_q + 4] = [o[0], o[1], R[0, 0], R[1, 0]]
        v[n, jb.idx_v:jb.idx_v + 3] = [vb[0], vb[1], w]
        a[n, jb.idx_v:jb.idx_v + 3] = [ab[0], ab[1], al]
    for _, ip, ic, _ in rb.joints:
        jj = model.joints[jid[ic]]
        q[:, jj.idx_q] = st.angle[:, ic] - st.angle[:, ip]
        v[:, jj.idx_v] = st.omega[:, ic] - st.omega[:, ip]
        a[:, jj.idx_v] = st.alpha[:, ic] - st.alpha[:, ip]
    origins = np.array(st.proximal)              # body-frame origins: proximal-side joints
    for joint in rb.joints:
        origins[:, joint[2]] = [_joint_point(st, n, joint, rb) for n in range(N)]
    feet = [st.index("foot_r"), st.index("foot_l")]
    ti = st.index("trunk")
    gf = np.nan_to_num(res.ground_force)
    gm = np.nan_to_num(res.ground_moment)
    fext = []
    for n in range(N):
        fl = [pin.Force.Zero() for _ in range(model.njoints)]
        for k, i in enumerate(feet):
            R = _rot2(st.angle[n, i]).T
            lin = R @ gf[n, k]
            fl[jid[i]] = pin.Force(np.r_[lin, 0.0], np.array([0.0, 0.0, gm[n, k]]))
        if pack is not None:           # force at the trunk COM -> moment about the frame origin
            R = _rot2(st.angle[n, ti]).T
            F = pack.force[n]
            d = st.com[n, ti] - origins[n, ti]
            fl[jid[ti]] = pin.Force(np.r_[R @ F, 0.0], np.array(
                [0.0, 0.0, pack.moment[n] + d[0] * F[1] - d[1] * F[0]]))
        fext.append(fl)
    return q, v, a, fext


def id_vs_pinocchio(frames, cfg, n_frames: int, repeats: int, stream_frames: int) -> dict:
    import pinocchio as pin
    from loadcarriage_ros.core.inverse_dynamics import (IDModel, InverseDynamicsStream,
                                                        inverse_dynamics)
    from loadcarriage_ros.core.pipeline import run_batch
    from loadcarriage_ros.core.types import BodyWrench, ContactState
    lf = U.looped(frames, cfg, n_frames)
    tr = run_batch(lf, cfg.with_lag(None))
    st, contact = tr.states, tr.contact
    N = len(st)
    pack = BodyWrench("trunk", _pack_rows(tr), _pack_rows(tr, moment=True))
    body = cfg.body
    model, jid, rb, _ = pinocchio_model(body, st)
    data = model.createData()
    res0 = inverse_dynamics(body, st, contact, pack, **cfg.id_params)
    q, v, a, fext = pinocchio_inputs(model, jid, rb, st, res0, pack)
    M = min(stream_frames, N)
    singles = [(st.take(slice(n, n + 1)),
                ContactState(stance=contact.stance[n:n + 1], ds_progress=contact.ds_progress[n:n + 1],
                             leading=contact.leading[n:n + 1],
                             ds_duration=contact.ds_duration[n:n + 1]),
                BodyWrench("trunk", pack.force[n:n + 1], pack.moment[n:n + 1])) for n in range(M)]
    # the Model/Data call on prepared float64 arrays, as pin.rnea gets prepared q, v, a, fext
    idm = IDModel.build(body, st.names, **cfg.id_params)
    idd = idm.create_data()
    prepared = [(np.ascontiguousarray(s.proximal), np.ascontiguousarray(s.distal),
                 np.ascontiguousarray(s.com), np.ascontiguousarray(s.com_acc),
                 np.ascontiguousarray(s.omega), np.ascontiguousarray(s.alpha),
                 bool(s.valid[0]), bool(c.stance[0, 0]), bool(c.stance[0, 1]),
                 float(c.ds_progress[0]), int(c.leading[0]), float(s.floor_y),
                 w.force[0].tolist(), float(w.moment[0])) for s, c, w in singles]
    ours_batch, ours_stream, ours_kernel, pin_rnea, ours_read = [], [], [], [], []
    fields = ("ground_force", "cop", "ground_moment", "joint_force", "joint_moment",
              "joint_position", "joint_power", "residual_force", "residual_moment",
              "total_ground_force", "total_ground_moment", "hs_ratio", "flags", "counts",
              "ds_memory", "t")
    for _ in range(repeats):          # alternate the sides
        gc.collect()
        t0 = time.perf_counter()
        inverse_dynamics(body, st, contact, pack, **cfg.id_params)
        ours_batch.append((time.perf_counter() - t0) / N)
        t0 = time.perf_counter()
        for n in range(N):
            pin.rnea(model, data, q[n], v[n], a[n], fext[n])
        pin_rnea.append((time.perf_counter() - t0) / N)
        stream = InverseDynamicsStream(body, **cfg.id_params)
        t0 = time.perf_counter()
        for s, c, w in singles:
            stream.step(s, c, w)
        ours_stream.append((time.perf_counter() - t0) / M)
        stream = InverseDynamicsStream(body, **cfg.id_params)
        t0 = time.perf_counter()
        for s, c, w in singles:       # the step's FrameResult makes its fields when read
            r = stream.step(s, c, w)
            for k in fields:
                getattr(r, k)
        ours_read.append((time.perf_counter() - t0) / M)
        t0 = time.perf_counter()
        for args in prepared:
            idm.solve(idd, *args)
        ours_kernel.append((time.perf_counter() - t0) / M)
        t0 = time.perf_counter()
        for n in range(M):
            pin.rnea(model, data, q[n], v[n], a[n], fext[n])
        pin_rnea.append((time.perf_counter() - t0) / M)
    pb, ps, pk, pp = (U.median(x) * 1e6 for x in (ours_batch, ours_stream, ours_kernel, pin_rnea))
    # per-repeat ratios (each from the same repeat's Pinocchio run, side by side)
    rk = [k / p for k, p in zip(ours_kernel, pin_rnea[1::2])]
    rs = [s / p for s, p in zip(ours_stream, pin_rnea[1::2])]
    rr = [s / p for s, p in zip(ours_read, pin_rnea[1::2])]
    pr = U.median(ours_read) * 1e6
    return {"frames": N, "stream_frames": M, "repeats": repeats,
            "ours_batch_us_per_frame": pb, "ours_stream_us_per_frame": ps,
            "ours_kernel_us_per_frame": pk, "pinocchio_rnea_us_per_frame": pp,
            "ratio_batch_to_pinocchio": pb / pp, "ratio_stream_to_pinocchio": ps / pp,
            "ratio_kernel_to_pinocchio": pk / pp,
            "ratio_kernel_to_pinocchio_per_repeat": rk,
            "ratio_stream_to_pinocchio_per_repeat": rs,
            "ours_stream_read_all_us_per_frame": pr, "ratio_stream_read_all_to_pinocchio": pr / pp,
            "ratio_stream_read_all_to_pinocchio_per_repeat": rr,
            "samples_us": {"ours_batch": [x * 1e6 for x in ours_batch],
                           "ours_stream": [x * 1e6 for x in ours_stream],
                           "ours_kernel": [x * 1e6 for x in ours_kernel],
                           "ours_stream_read_all": [x * 1e6 for x in ours_read],
                           "pinocchio": [x * 1e6 for x in pin_rnea]},
            "pinocchio_version": pin.__version__,
            "note": "Pinocchio: pin.rnea(model, data, q, v, a, fext) called once per frame from "
                    "Python (q, v, a, fext prepared beforehand), timed twice per repeat (over "
                    "all frames, after the batch call, and over the streamed frames, after the "
                    "kernel call); ours: inverse_dynamics over all frames at once (batch), "
                    "InverseDynamicsStream.step with N = 1 (SegmentStates in, IDResult out: "
                    "what the graph's inverse-dynamics node calls per frame; its FrameResult "
                    "makes each field on first read, so 'stream_read_all' also times the step "
                    "followed by reading every field) and IDModel.solve "
                    "(IDModel/IDData, the frame's float64 arrays prepared beforehand: the equivalent of "
                    "pin.rnea(model, data, ...))."}


def id_stream_profile(frames, cfg, n_frames: int) -> list:
    """cProfile of InverseDynamicsStream.step over n_frames single frames (where the N = 1
    call's time goes: the kernel, the input conversion, the IDResult)."""
    from loadcarriage_ros.core.inverse_dynamics import InverseDynamicsStream
    from loadcarriage_ros.core.pipeline import run_batch
    from loadcarriage_ros.core.types import BodyWrench, ContactState
    tr = run_batch(U.looped(frames, cfg, n_frames), cfg.with_lag(None))
    st, c = tr.states, tr.contact
    F, Mo = _pack_rows(tr), _pack_rows(tr, moment=True)
    singles = [(st.take(slice(n, n + 1)), ContactState(
        c.stance[n:n + 1], c.ds_progress[n:n + 1], c.leading[n:n + 1], c.ds_duration[n:n + 1]),
        BodyWrench("trunk", F[n:n + 1], Mo[n:n + 1])) for n in range(len(st))]

    def run():
        s = InverseDynamicsStream(cfg.body, **cfg.id_params)
        for args in singles:
            s.step(*args)
    return U.profile_top(run, n=10)


def _pack_rows(tr, moment: bool = False):
    """The pack wrench on every row of the trial (run_batch's periodic steady-state reuse)."""
    from loadcarriage_ros.core.pipeline import first_cycle_rows
    w = tr.pack.wrench
    arr = w.moment if moment else w.force
    if len(arr) == len(tr.states):
        return arr
    i0, _ = first_cycle_rows(tr.states.t, tr.cycles)
    return arr[tr.pack_rows - i0]


# ----------------------------------------------------------------------------- streaming
def streaming_cost(frames, cfg, n_frames: int, rate_hz: float) -> dict:
    from loadcarriage_ros.core.pipeline import StreamingPipeline
    f120 = U.resample(frames, rate_hz)
    lf = U.looped(f120, cfg, n_frames)
    sp = StreamingPipeline(cfg, lf.names, rate_hz, lf.floor_y)
    dts = np.empty(len(lf))
    out_frames = 0
    gc.collect()
    for k in range(len(lf)):
        t0 = time.perf_counter()
        out_frames += len(sp.step(lf.t[k], lf.proximal[k], lf.distal[k]))
        dts[k] = time.perf_counter() - t0
    out_frames += len(sp.flush())
    if out_frames != len(lf):
        raise RuntimeError(f"streaming produced {out_frames} of {len(lf)} frames")
    us = dts * 1e6
    warm = us[cfg.lag_frames + 10:]
    budget = 1e6 / rate_hz
    return {"frames": len(lf), "rate_hz": rate_hz, "lag_frames": cfg.lag_frames,
            "p50_us": U.pct(warm, 50), "p99_us": U.pct(warm, 99), "max_us": float(warm.max()),
            "mean_us": float(warm.mean()), "frame_budget_us": budget,
            "over_budget_frames": int((warm > budget).sum())}


def streaming_stages(frames, cfg, n_frames: int, rate_hz: float) -> dict:
    """Where a streamed frame's time goes, per stage: each stage call of one StreamingPipeline
    (screen, kinematics, contact, pack, inverse dynamics, MEE; whichever of them the pipeline
    has) wrapped in a perf_counter timer, summed per input frame; per stage the median and the
    mean over the warm frames, µs (``glue``: the rest of ``step``, i.e. per-frame SegmentStates
    slicing, FrameResult, bookkeeping). The medians are what a p50 frame spends (the means
    carry the load spikes of a shared machine). Timers add ~0.3 µs per call."""
    import loadcarriage_ros.core.pipeline as PL
    lf = U.looped(U.resample(frames, rate_hz), cfg, n_frames)
    sp = PL.StreamingPipeline(cfg, lf.names, rate_hz, lf.floor_y)
    n = len(lf)
    per: dict = {}
    cur = [0]

    def timed(fn, key):
        arr = per.setdefault(key, np.zeros(n))

        def w(*a, **k):
            t0 = time.perf_counter()
            r = fn(*a, **k)
            arr[cur[0]] += time.perf_counter() - t0
            return r
        return w
    for attr, key in (("screen", "screening"), ("kin", "kinematics"), ("contact", "gait/contact"),
                      ("id", "inverse dynamics"), ("mee", "MEE")):
        stage = getattr(sp, attr, None)
        if stage is not None and hasattr(stage, "step"):
            stage.step = timed(stage.step, key)
            if hasattr(stage, "put"):     # the pipeline's call without the input dataclass
                stage.put = timed(stage.put, key)
    orig_pack = getattr(PL, "pack_frame", None)
    if orig_pack is not None:
        PL.pack_frame = timed(orig_pack, "pack (RK4 + straps)")
    total = np.zeros(n)
    try:
        gc.collect()
        for k in range(n):
            cur[0] = k
            t0 = time.perf_counter()
            sp.step(lf.t[k], lf.proximal[k], lf.distal[k])
            total[k] = time.perf_counter() - t0
    finally:
        if orig_pack is not None:
            PL.pack_frame = orig_pack
    warm = slice(cfg.lag_frames + 10, n)
    per["glue"] = total - sum(per.values())
    med = {k: float(np.median(v[warm])) * 1e6 for k, v in per.items()}
    mean = {k: float(np.mean(v[warm])) * 1e6 for k, v in per.items()}
    return {"frames": n - warm.start, "rate_hz": rate_hz,
            "total_us_p50": float(np.median(total[warm])) * 1e6,
            "total_us_mean": float(np.mean(total[warm])) * 1e6,
            "stages_us_p50": dict(sorted(med.items(), key=lambda kv: -kv[1])),
            "stages_us_mean": dict(sorted(mean.items(), key=lambda kv: -kv[1]))}


#: the kinematics estimators timed alone (``kinematics_estimators``): config estimator and params
ESTIMATOR_SPECS = {"butterworth": ("butterworth", {}),
                   "butterworth:end_pad_factor=2": ("butterworth", {"end_pad_factor": 2}),
                   "kalman": ("kalman", {}),
                   "predictive": ("predictive", {})}


def kinematics_estimators(frames, cfg, n_frames: int, rate_hz: float, specs=None) -> dict:
    """The kinematics stage alone (``KinematicsStage.step`` per frame: time base, gap stage,
    filter, derivatives, the N = 1 SegmentStates) for each estimator of ``ESTIMATOR_SPECS`` at
    the config's lag, on the trial resampled to ``rate_hz`` and looped: µs per frame, p50 and
    p99 over the warm frames (after 2 x edge_frames: the runs' start transients)."""
    from dataclasses import replace
    from loadcarriage_ros.core.pipeline import KinematicsContact, KinematicsContactParams
    from loadcarriage_ros.core.screening import RawFrame
    lf = U.looped(U.resample(frames, rate_hz), cfg, n_frames)
    raws = [RawFrame(lf.t[k], lf.proximal[k], lf.distal[k]) for k in range(len(lf))]
    out = {}
    for name in specs or ESTIMATOR_SPECS:
        est, ep = ESTIMATOR_SPECS[name]
        c = replace(cfg, estimator=est, estimator_params={**cfg.estimator_params, **ep})
        stage = KinematicsContact(KinematicsContactParams(c, rate_hz), lf.names,
                                  lf.floor_y).kinematics
        dts = np.empty(len(raws))
        gc.collect()
        for k, r in enumerate(raws):
            t0 = time.perf_counter()
            stage.step(r)
            dts[k] = time.perf_counter() - t0
        warm = dts[2 * stage.kin.edge_frames * 2 + cfg.lag_frames:] * 1e6
        out[name] = {"p50_us": U.pct(warm, 50), "p99_us": U.pct(warm, 99),
                     "frames": int(warm.size)}
    return out


def streaming_profile(frames, cfg, n_frames: int, rate_hz: float) -> list:
    from loadcarriage_ros.core.pipeline import StreamingPipeline
    lf = U.looped(U.resample(frames, rate_hz), cfg, n_frames)

    def run():
        sp = StreamingPipeline(cfg, lf.names, rate_hz, lf.floor_y)
        for k in range(len(lf)):
            sp.step(lf.t[k], lf.proximal[k], lf.distal[k])
        sp.flush()
    return U.profile_top(run, n=15)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(U.REPO / "bench" / "_parts" / "core.json"))
    ap.add_argument("--batch-frames", type=int, default=100_000)
    ap.add_argument("--batch-repeats", type=int, default=3)
    ap.add_argument("--batch-warmup-frames", type=int, default=2000,
                    help="untimed first run_batch of each flavour on this many frames (kernels "
                         "loaded from numba's cache, lazy imports); 0 = time the cold first call")
    ap.add_argument("--id-frames", type=int, default=7_400)
    ap.add_argument("--stream-frames", type=int, default=6_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profile-frames", type=int, default=3_000)
    ap.add_argument("--estimators", default="butterworth,butterworth:end_pad_factor=2,kalman",
                    help="comma-separated kinematics estimators timed alone (ESTIMATOR_SPECS; "
                         "predictive is slow: not by default)")
    ap.add_argument("--profile-batch", action="store_true",
                    help="profile the batch even when it meets its targets (--profile-frames "
                         "frames)")
    ap.add_argument("--no-profile", action="store_true",
                    help="skip the cProfile runs (for side-by-side runs, bench/compare_ref.py)")
    ap.add_argument("--only", default="id,streaming,batch",
                    help="comma-separated parts to run (id, streaming, batch); default all")
    args = ap.parse_args(argv)
    parts = set(args.only.split(","))
    if not parts <= {"id", "streaming", "batch"}:
        ap.error(f"--only {args.only!r}: expected a comma-separated subset of id,streaming,batch")
    frames = U.load_bag()
    cfg = U.config()
    doc: dict = {"machine": U.machine()}
    t0 = time.monotonic()
    prof = {}
    if "id" in parts:
        doc["id_vs_pinocchio"] = id_vs_pinocchio(frames, cfg, args.id_frames, args.repeats,
                                                 min(args.id_frames, 2000))
        idp = doc["id_vs_pinocchio"]
        print(f"ID: ours {idp['ours_batch_us_per_frame']:.2f} us/frame batch, "
              f"{idp['ours_stream_us_per_frame']:.1f} us stream step, "
              f"{idp['ours_kernel_us_per_frame']:.1f} us IDModel.solve, "
              f"{idp['ours_stream_read_all_us_per_frame']:.1f} us step + every field read; "
              f"Pinocchio "
              f"{idp['pinocchio_rnea_us_per_frame']:.2f} us (kernel "
              f"{idp['ratio_kernel_to_pinocchio']:.1f}x, step "
              f"{idp['ratio_stream_to_pinocchio']:.1f}x)", flush=True)
        prof["id_stream"] = id_stream_profile(frames, cfg, min(args.id_frames, 2000))
    rate = U.REALTIME_HZ
    cfg120 = cfg   # lag_frames is in frames: at 120 Hz the default 12 frames = 100 ms
    if "streaming" in parts:
        doc["streaming"] = streaming_cost(frames, cfg120, args.stream_frames, rate)
        print(f"streaming: p50 {doc['streaming']['p50_us']:.0f} us, p99 "
              f"{doc['streaming']['p99_us']:.0f} us", flush=True)
        if not args.no_profile:
            prof["streaming"] = streaming_profile(frames, cfg120, args.profile_frames, rate)
        doc["streaming"]["stages"] = streaming_stages(frames, cfg120, args.profile_frames, rate)
        st = doc["streaming"]["stages"]
        print(f"  per stage (µs, median; total {st['total_us_p50']:.0f}): " + ", ".join(
            f"{k} {v:.0f}" for k, v in st["stages_us_p50"].items()), flush=True)
        specs = [x for x in args.estimators.split(",") if x]
        doc["streaming"]["kinematics_estimators"] = kinematics_estimators(
            frames, cfg120, args.profile_frames, rate, specs)
        print("  kinematics alone (µs p50 / p99): " + ", ".join(
            f"{k} {v['p50_us']:.0f} / {v['p99_us']:.0f}"
            for k, v in doc["streaming"]["kinematics_estimators"].items()), flush=True)
    if "batch" in parts:
        doc["batch"] = batch_throughput(frames, cfg, args.batch_frames, args.batch_repeats,
                                        args.batch_warmup_frames)
        print(f"batch: zero-phase {doc['batch']['zero_phase_fps_median']:.0f} frames/s, fixed "
              f"lag {doc['batch']['fixed_lag_fps_median']:.0f} frames/s", flush=True)
        if not args.no_profile and (args.profile_batch
                                    or doc["batch"]["zero_phase_fps_median"] < 100_000
                                    or doc["batch"]["fixed_lag_fps_median"] < 50_000):
            prof["batch"] = batch_profile(frames, cfg, args.profile_frames)
            for key in ("zero_phase", "fixed_lag"):
                bp = prof["batch"][key]
                print(f"  profile {key} ({prof['batch']['frames']} frames, "
                      f"{bp['total_s']:.3f} s): " + ", ".join(
                          f"{r['function'].split('/')[-1]} {r['cumtime_s'] * 1e3:.0f} ms"
                          for r in bp["project"]), flush=True)
    doc["profile"] = prof
    doc["elapsed_s"] = time.monotonic() - t0
    U.write_json(args.out, doc)
    print(f"wrote {args.out} ({doc['elapsed_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
