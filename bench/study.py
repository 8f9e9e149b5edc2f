"""Sections 1-3 of the speed study (run by bench.speed): measurements, and the budgets they are
held to (BUDGETS; speed.md says of each whether it is met).

1. whole closed-loop step at N = 3 (paper-encounter, daqp) against the naive path of
   bench.baselines, the step taken apart, the builder alone against the loop builder, and the
   step against DAQP's own time;
2. wrapper overhead: each backend's solve wall time against its own reported time, on a recorded
   closed-loop QP sequence replayed in order (N = 3 and N = 32), and where the time goes;
3. rnn: the compiled kernel against the numpy substep loop (time, per-step output, trajectory).
Each returns a dict of plain numbers (speed.json); times are medians [us] unless named otherwise.

The breakdowns reach into package internals (private names) only inside `piece`: one whose
internals moved is reported as a missing number (None) with the error as its note. Constants
and kernels the package has (statuses, DAQP's infinity, the step's end) come from it.
"""

from __future__ import annotations

import cProfile
import math
import pstats
import time
from functools import partial
from pathlib import Path

import numpy as np

from scara_qp import Builder, simulate
from scara_qp.backends import make_backend, timed_solve
from scara_qp.backends.daqp import DAQP_INF
from scara_qp.backends.kkt import residuals, violation_and_active
from scara_qp.backends.patterns import Window
from scara_qp.model.clearance import metric_pairs, pair_gaps
from scara_qp.simulation.step import USABLE as STEP_USABLE
from scara_qp.simulation.step import advance as step_advance

from .baselines import loop_build, naive_run
from .common import (
    LARGE,
    RECORDER,
    SMALL,
    fresh,
    load,
    med_us,
    p95_us,
    per_call_ns,
    record,
    replay,
    replay_specs,
)

BUDGETS = {
    "step_vs_naive": 10.0,  # naive step / package step >=
    "builder_vs_loop": 10.0,  # loop builder / Builder >=
    "step_vs_daqp_own": 4.0,  # package step / DAQP's API call on the full QP <=
    "rnn_compiled_vs_numpy": 20.0,  # numpy step / compiled step >=
    "rnn_output": 1e-10,  # per-step output difference <=
    "rnn_trajectory": 1e-6,  # closed-loop trajectory difference <=
    "n64_step_ms": 2.0,  # fastest backend's step at N = 64 <
    "slope": 1.3,  # its log-log slope of step time against N, 16..128 <
    "wall_over_own": 2.0,  # a backend's wall / own time above this gets a profile
    "capsules_vs_link_pairs": 2.0,  # capsule step, point-to-link / link-pair rows <= (grid-64)
}
USABLE = [s.value for s in STEP_USABLE]
START = time.perf_counter()


def log(msg: str) -> None:
    print(f"[{time.perf_counter() - START:6.1f} s] {msg}", flush=True)


def piece(out: dict, name: str, fn, args_list: list, resolve: bool = False) -> None:
    """out[name] = median [us] of fn(*args) over args_list, after a warm pass over the first 20
    (resolve: fn() gives the function, for one made of package internals). None, with
    out["notes"][name] the error, when it fails: the internals it uses moved."""
    try:
        fn = fn() if resolve else fn
        per_call_ns(fn, args_list[:20])
        out[name] = med_us(per_call_ns(fn, args_list))
    except Exception as error:
        out[name] = None
        out.setdefault("notes", {})[name] = f"not measured: {error!r}"


# ---- target 1: whole step and builder at N = 3 -------------------------------------------


def step_study(rounds: int, warmup: int = 100) -> dict:
    sc = load(*SMALL)
    sc_off = load(SMALL[0], (*SMALL[1], "safety.cull=false"))
    simulate(sc, make_backend("daqp"), steps=200)  # compile caches, imports
    naive_run(sc, steps=200)
    keys = ("package", "package_cull_off", "naive")
    step = {k: [] for k in keys}
    wall = {k: [] for k in keys}
    build, solve, own = [], [], []
    s = slice(warmup, None)
    for r in range(rounds):
        for key, scen in (("package", sc), ("package_cull_off", sc_off)):
            t0 = time.perf_counter()
            tr = simulate(scen, make_backend("daqp"))
            wall[key].append((time.perf_counter() - t0) / tr.n_steps * 1e6)
            step[key].append(tr.step_ns[s])
            if key == "package":
                ref = tr
                build.append(tr.build_ns[s])
                solve.append(tr.solve_ns[s])
                own.append(tr.solver_time[s])
        t0 = time.perf_counter()
        nv = naive_run(sc)
        wall["naive"].append((time.perf_counter() - t0) / sc.n_steps * 1e6)
        step["naive"].append(nv.step_ns[s])
        log(
            f"  round {r + 1}/{rounds}: package {med_us(step['package'][-1]):.1f} us, "
            f"cull off {med_us(step['package_cull_off'][-1]):.1f} us, "
            f"naive {med_us(step['naive'][-1]):.1f} us per step (medians)"
        )
    pooled = {k: np.concatenate(v) for k, v in step.items()}
    build, solve = np.concatenate(build), np.concatenate(solve)
    out: dict = {
        "scenario": f"{SMALL[0]} ({', '.join(SMALL[1])}), {sc.n_steps} steps, warm-up {warmup}",
        "rounds": rounds,
        "step_us": {k: {"median": med_us(v), "p95": p95_us(v)} for k, v in pooled.items()},
        "step_us_round_medians": {k: [med_us(x) for x in v] for k, v in step.items()},
        "simulate_wall_us_per_step": {k: float(np.median(v)) for k, v in wall.items()},
        "package_breakdown_us": {
            "build": med_us(build),
            "solve_wall": med_us(solve),
            "daqp_own": float(np.nanmedian(np.concatenate(own)) * 1e6),
            "apply_euler_log_distances": med_us(pooled["package"] - build - solve),
        },
        "rows_mean": float(ref.rows.mean()),
        "rows_cull_off": int(Builder(sc_off).n_candidates),
        "trajectory_max_abs_diff_q": float(np.abs(nv.q - ref.q).max()),
        "trajectory_max_abs_diff_dq": float(np.abs(nv.dq - ref.dq).max()),
    }
    med = {k: v["median"] for k, v in out["step_us"].items()}
    rm = out["step_us_round_medians"]
    out["ratio_naive_over_package"] = med["naive"] / med["package"]
    out["ratio_naive_over_package_cull_off"] = med["naive"] / med["package_cull_off"]
    out["ratio_naive_over_package_round_min"] = min(
        n / p for n, p in zip(rm["naive"], rm["package"], strict=True)
    )
    out["anatomy_us"] = step_anatomy(ref)
    out["builder"] = builder_study(ref, rounds)
    out["stretch"] = stretch_study(ref, med["package"], out["package_breakdown_us"]["daqp_own"])
    return out


def daqp_pieces(qps: list, dt: float) -> dict:
    """The package's DAQP backend taken apart on fresh copies of a QP sequence (as a closed
    loop hands them over): the whole timed solve (one compiled call, daqp.solve_compiled,
    writes the inputs and the warm start, calls DAQP's C entry and maps the answer back), of
    which DAQP's own time; `prepare` alone (the inputs of the whole QP); for comparison,
    daqp.solve (the c_api=false path) on prepare's arguments, copied."""
    import daqp

    be = make_backend("daqp")
    be.start(dt)
    calls = [tuple(a.copy() for a in be.prepare(fresh(qp))[1]) for qp in qps]
    be = make_backend("daqp")
    be.start(dt)
    sols = [timed_solve(be, fresh(qp))[0] for qp in qps]
    be = make_backend("daqp")
    be.start(dt)
    total, prep, wrapper = (
        f"daqp backend solve (timed_solve; DAQP called by {be.path})",
        "  prepare alone: the inputs of the whole QP and its warm start",
        "  (for comparison: daqp.solve on prepare's arguments, the c_api=false path)",
    )
    out: dict = {}
    piece(out, total, partial(timed_solve, be), fresh_args(qps))
    own = [s.solver_time for s in sols if s.solver_time is not None]
    out["    of which DAQP's own time"] = float(np.median(own)) * 1e6 if own else None
    piece(out, prep, be.prepare, fresh_args(qps))
    piece(out, wrapper, daqp.solve, calls)
    return out


def fresh_args(qps: list) -> list[tuple]:
    return [(fresh(qp),) for qp in qps]


def step_anatomy(ref, every: int = 5) -> dict:
    """Median cost [us] of each piece of the package's N = 3 step, each timed alone on the
    recorded states (indented names are parts of the piece above), then the bookkeeping that
    simulate does off the timed path."""
    from scara_qp.model import problem

    sc = ref.scenario
    b = Builder(sc)
    states = [(ref.q[k], ref.t[k]) for k in range(100, ref.n_steps, every)]
    built = [b.assemble(q, t) for q, t in states]
    qps = [qp for qp, _ in built]
    out: dict = {}
    assemble, kernel = "Builder.assemble", "  _assemble kernel call (returns 2 packed arrays)"
    piece(out, assemble, b.assemble, states)
    fixed = ("_params", "_table", "pairs", "_reach", "_feat")  # the kernel's arguments, q and t

    def kernel_call():  # resolved inside piece: package internals
        head, rows = [getattr(b, a) for a in fixed], (b._rows_f, b._rows_i)
        return lambda q, t: problem._assemble(*head, q, t, *rows)

    args = [(np.ascontiguousarray(q, float), float(t)) for q, t in states]
    piece(out, kernel, kernel_call, args, resolve=True)
    if out[assemble] is not None and out[kernel] is not None:
        out["  views of the packed arrays, QP and Pose"] = out[assemble] - out[kernel]
    out |= daqp_pieces(qps, sc.dt)
    be = make_backend("daqp")
    be.start(sc.dt)
    sols = [be.solve(fresh(qp)) for qp in qps]
    S, pairs = len(states), metric_pairs(sc.arms)
    gaps = pair_gaps(sc.arms, pairs)
    logs = (np.zeros((S, *sc.q0.shape)), np.zeros((S, sc.q0.size)), np.zeros((S, *sc.q0.shape)))
    advance = [
        (s.x, qp.lb, qp.ub, sc.dt, pose.points, pairs, gaps, k, *logs)
        for k, (s, (qp, pose)) in enumerate(zip(sols, built, strict=True))
    ]
    piece(out, "step.advance: clip, Euler, logs, distances (compiled)", step_advance, advance)
    off = "off the timed path:"
    check = [(qp, s.x, 1e-6) for s, qp in zip(sols, qps, strict=True)]
    piece(out, f"{off} kkt.violation_and_active", violation_and_active, check)
    kkt = [(qp, s.x, s.z, s.z_box) for s, qp in zip(sols, qps, strict=True)]
    piece(out, f"{off} kkt.residuals", residuals, kkt)
    return out


def builder_study(ref, rounds: int) -> dict:
    """Builder.assemble against loop_build on the states of the recorded closed loop."""
    out = {}
    large = record(*LARGE)
    cases = [("N=3", SMALL, ref, 100, 5, 5), ("N=32", LARGE, large, 0, 1, 40)]
    for label, (name, ov), tr, first, every, loop_every in cases:
        sc, sc_off = load(name, ov), load(name, (*ov, "safety.cull=false"))
        states = [(tr.q[k], tr.t[k]) for k in range(first, tr.n_steps, every)]
        loop_states = states[::loop_every]
        b, b_off = Builder(sc), Builder(sc_off)
        for fn in (b.assemble, b_off.assemble):
            per_call_ns(fn, states[:20])  # compile and warm
        loop = partial(loop_build, sc)
        times = {"builder": [], "builder_cull_off": [], "loop": []}
        for _ in range(rounds):
            times["builder"].append(per_call_ns(b.assemble, states))
            times["builder_cull_off"].append(per_call_ns(b_off.assemble, states))
            times["loop"].append(per_call_ns(loop, loop_states))
        pooled = {k: np.concatenate(v) for k, v in times.items()}
        res = {k: {"median": med_us(v), "p95": p95_us(v)} for k, v in pooled.items()}
        loop_us = res["loop"]["median"]
        res |= {
            "states": len(states),
            "loop_states": len(loop_states),
            "rows_cull_off": int(b_off.n_candidates),
            "ratio_loop_over_builder": loop_us / res["builder"]["median"],
            "ratio_loop_over_builder_cull_off": loop_us / res["builder_cull_off"]["median"],
        }
        out[label] = res
        log(
            f"  builder {label}: Builder {res['builder']['median']:.1f} us (cull off "
            f"{res['builder_cull_off']['median']:.1f} us), loop {loop_us:.1f} us"
        )
    return out


def stretch_study(ref, step_us: float, own_us: float) -> dict:
    """The step against DAQP's own solve time of the N = 3 QP, two ways. The anchor
    ("DAQP's own API solves in about 6 us", 6 variables, 24 rows) is the wall time of one
    daqp.solve call on the full QP, cold: measured here on the recorded states. DAQP's internal
    timer (solve + setup time, the 'solver's own' column) is also given, on those QPs and on the
    package's culled ones; it leaves out the Python call itself."""
    import daqp

    sc = ref.scenario
    calls, own_full = [], []
    for k in range(100, ref.n_steps, 10):
        qp = loop_build(sc, ref.q[k], ref.t[k])
        bu = np.concatenate([qp.ub, qp.h])
        bl = np.concatenate([qp.lb, np.full(qp.h.size, -DAQP_INF)])
        calls.append((qp.H, qp.f, qp.G, bu, bl))
        *_, info = daqp.solve(*calls[-1])
        own_full.append((info["solve_time"] + info["setup_time"]) * 1e6)
    per_call_ns(daqp.solve, calls[:20])
    api = med_us(per_call_ns(daqp.solve, calls))
    full = float(np.median(own_full))
    return {
        "rows": int(calls[0][2].shape[0]),
        "daqp_api_us_full_cold": api,
        "daqp_own_us_culled": own_us,
        "daqp_own_us_full_cold": full,
        "ratio_step_over_api_full_cold": step_us / api,
        "ratio_step_over_own_culled": step_us / own_us,
        "ratio_step_over_own_full_cold": step_us / full,
    }


# ---- target 2: wrapper overhead ----------------------------------------------------------


def where_time_goes(spec: str, qps, dt: float, skip: int, count: int, top: int = 5) -> list:
    """cProfile of count solves (fresh QP copies) after `skip` unprofiled ones: the top entries
    by own time. A compiled extension's call is charged to the Python function that makes it."""
    backend = make_backend(spec)
    backend.start(dt)
    for qp in qps[:skip]:
        timed_solve(backend, fresh(qp))
    todo = [fresh(qp) for qp in qps[skip : skip + count]]
    prof = cProfile.Profile()
    prof.enable()
    for qp in todo:
        timed_solve(backend, qp)
    prof.disable()
    stats = pstats.Stats(prof).stats
    total = sum(v[2] for v in stats.values()) or 1.0
    entries = []
    for (path, line, func), (_, calls, tt, _, _) in stats.items():
        if "disable" in func and "Profiler" in func:
            continue
        where = func if path == "~" else f"{func} ({Path(path).name}:{line})"
        entries.append((tt, where, calls))
    entries.sort(reverse=True)
    return [
        {"where": w, "share": tt / total, "us_per_solve": tt / len(todo) * 1e6, "calls": c}
        for tt, w, c in entries[:top]
    ]


def row_set_stats(qps) -> dict:
    """How stable the set of present rows is along a sequence: the fraction of steps whose row
    set differs from the previous step's, how many distinct rows the whole run uses, and the
    fraction of steps on which a workspace window (osqp, clarabel, proxqp, piqp sparse) is
    rebuilt, the first step's build left out (the same Window the backends keep)."""
    ids = [frozenset(qp.row_id.tolist()) for qp in qps]
    changed = [a != b for a, b in zip(ids[:-1], ids[1:], strict=True)]
    window = Window()
    rebuilt = [window.refresh(qp) for qp in qps][1:]
    return {
        "row_set_changed_fraction": float(np.mean(changed)) if changed else 0.0,
        "rows_union": len(frozenset().union(*ids)),
        "window_rebuilt_fraction": float(np.mean(rebuilt)) if rebuilt else 0.0,
        "window_rows_final": window.size,
    }


def backend_row(spec: str, rec, warmup: int, prof: int) -> dict:
    """One backend's replay of the recorded sequence, and where its time goes."""
    dt = rec.scenario.dt
    rp = replay(spec, rec.qps, dt)
    wall, own = rp.wall_ns[warmup:] / 1e3, rp.own_s[warmup:] * 1e6
    has_own = bool(np.isfinite(own).any())
    ratio = float(np.median(wall) / np.nanmedian(own)) if has_own else None
    row = {
        "backend": spec,
        "wall_us_median": float(np.median(wall)),
        "wall_us_p95": float(np.percentile(wall, 95)),
        "own_us_median": float(np.nanmedian(own)) if has_own else None,
        "overhead_us_median": float(np.nanmedian(wall - own)) if has_own else None,
        "ratio_wall_over_own": ratio,
        "own_exceeds_wall_steps": float(np.mean(own > wall)) if has_own else None,
        "usable_fraction": float(np.isin(rp.status[warmup:], USABLE).mean()),
        "x_max_abs_diff_vs_recorder": float(np.abs(rp.x - rec.dq).max()),
    }
    if ratio is not None and ratio > BUDGETS["wall_over_own"]:
        row["where"] = where_time_goes(spec, rec.qps, dt, 5, prof)
        if spec == "daqp":
            row["pieces_us"] = daqp_pieces(rec.qps[warmup : warmup + 300], dt)
    return row


def overhead_study() -> dict:
    out = {}
    for label, (name, ov), warmup, prof in (("N=3", SMALL, 100, 1000), ("N=32", LARGE, 20, 100)):
        rec = record(name, ov)
        log(
            f"  {label}: recorded {len(rec.qps)} QPs of {name} with {RECORDER}, "
            f"{rec.rows.mean():.0f} rows and {rec.active.mean():.1f} active on average"
        )
        rows = []
        for spec in replay_specs():
            try:
                row = backend_row(spec, rec, warmup, prof)
            except Exception as error:  # a broken backend is a row, not a crash
                rows.append({"backend": spec, "error": repr(error)})
                log(f"    {spec:20s} error: {error!r}")
                continue
            rows.append(row)
            r = row["ratio_wall_over_own"]
            own_text = (
                "own (none reported)"
                if r is None
                else f"own {row['own_us_median']:9.1f} us  ratio {r:6.2f}"
            )
            log(f"    {spec:20s} wall {row['wall_us_median']:9.1f} us  {own_text}")
        out[label] = {
            "scenario": f"{name} ({', '.join(ov)})",
            "qps": len(rec.qps),
            "warmup": warmup,
            "rows_mean": float(rec.rows.mean()),
            "candidates": int(rec.qps[0].n_candidates),
            "active_mean": float(rec.active.mean()),
            **row_set_stats(rec.qps),
            "backends": rows,
        }
    return out


# ---- target 3: rnn compiled against numpy ------------------------------------------------


def rnn_study(warmup: int = 100) -> dict:
    """The rnn backend compiled and numpy (public: the closed loops), then its kernels alone
    from the same recorded states (rnn_kernels)."""
    sc = load("paper-encounter", ("duration=2",))
    simulate(sc, make_backend("rnn"), steps=50)  # compile
    t0 = time.perf_counter()
    tc = simulate(sc, make_backend("rnn"), keep_qps=True)
    wall_c = time.perf_counter() - t0
    log(f"  compiled closed loop: {sc.n_steps} steps in {wall_c:.1f} s")
    t0 = time.perf_counter()
    tn = simulate(sc, make_backend("rnn:compiled=false"))
    wall_n = time.perf_counter() - t0
    log(f"  numpy closed loop: {sc.n_steps} steps in {wall_n:.1f} s")
    k0 = make_backend("rnn").settings["k0"]
    s = slice(warmup, None)
    res = {
        "scenario": f"paper-encounter (duration=2), {sc.n_steps} steps, k0 = {k0:g}",
        "rows_mean": float(tc.rows.mean()),
        "substeps_median": float(np.median(tc.iterations)),
        "step_us": {"compiled": med_us(tc.step_ns[s]), "numpy": med_us(tn.step_ns[s])},
        "solve_us": {"compiled": med_us(tc.solve_ns[s]), "numpy": med_us(tn.solve_ns[s])},
        "closed_loop_wall_s": {"compiled": wall_c, "numpy": wall_n},
        "trajectory_max_abs_diff_q": float(np.abs(tc.q - tn.q).max()),
        "trajectory_max_abs_diff_dq": float(np.abs(tc.dq - tn.dq).max()),
    }
    res["ratio_step"] = res["step_us"]["numpy"] / res["step_us"]["compiled"]
    res["ratio_solve"] = res["solve_us"]["numpy"] / res["solve_us"]["compiled"]
    try:
        res |= rnn_kernels(tc, k0 * sc.dt, warmup)
    except Exception as error:  # the kernel module's names moved: numbers missing, noted
        res["kernels_error"] = f"not measured: {error!r}"
    return res


def rnn_kernels(tc, span: float, warmup: int, every: int = 5) -> dict:
    """Replay the compiled closed loop's network state step by step through both kernels of
    scara_qp.backends.rnn_kernel (private): their times and the largest output difference."""
    from scara_qp.backends.rnn_kernel import (
        HAVE_NUMBA,
        step_bound,
        substeps_compiled,
        substeps_numpy,
    )

    x = np.zeros(2 * tc.scenario.n_robots)
    lam_all = np.zeros(tc.qps[0].n_candidates)
    out_diff, replay_diff, t_comp, t_np = [], [], [], []
    clock = time.perf_counter_ns
    for k, qp in enumerate(tc.qps):
        lam = lam_all[qp.row_id]
        a_max = min(1.0, 1.0 / max(step_bound(qp.H_blocks, qp.columns, qp.values, qp.n), 1e-300))
        nsub = math.ceil(span / a_max)
        tail = (qp.h, qp.lb, qp.ub)
        cols, vals = np.ascontiguousarray(qp.columns), np.ascontiguousarray(qp.values)
        xc, lc = x.copy(), lam.copy()
        t0 = clock()
        a = span / nsub
        substeps_compiled(qp.H_blocks, qp.f, cols, vals, *tail, xc, lc, a, 1.0, nsub, 0.0, 1)
        t_comp.append(clock() - t0)
        if k % every == 0:
            xn, ln, G = x.copy(), lam.copy(), qp.G
            t0 = clock()
            substeps_numpy(qp.H_blocks, qp.f, G, *tail, xn, ln, span / nsub, 1.0, nsub, 0.0, 1)
            t_np.append(clock() - t0)
            out_diff.append(max(np.abs(xc - xn).max(), np.abs(lc - ln).max(initial=0.0)))
        replay_diff.append(np.abs(np.clip(xc, qp.lb, qp.ub) - tc.dq[k]).max())
        x = xc
        lam_all = np.zeros_like(lam_all)
        lam_all[qp.row_id] = lc
    res = {
        "have_numba": HAVE_NUMBA,
        "kernel_us": {
            "compiled": med_us(t_comp[warmup:]),
            "numpy": med_us(t_np[warmup // every :]),
        },
        "per_step_output_max_abs_diff": float(max(out_diff)),
        "per_step_steps_compared": len(out_diff),
        "reconstruction_vs_backend_max_abs_diff": float(max(replay_diff)),
    }
    res["ratio_kernel"] = res["kernel_us"]["numpy"] / res["kernel_us"]["compiled"]
    return res
