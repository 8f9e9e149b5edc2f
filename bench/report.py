"""speed.md from the results of bench.speed (a dict as in speed.json): one section per target
with the measured numbers, pass/fail against TARGETS, where the time goes, and a summary."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from . import scaling
from .targets import TARGETS


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def fmt(v, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}g}"


def report(res: dict) -> tuple[str, dict]:
    """speed.md's text and the pass/fail table."""
    checks, lines = {}, []
    m = res["machine"]
    lines += [
        "# Speed benchmarks",
        "",
        f"Written by `python -m bench.speed` in {res['elapsed_s']:.0f} s on {m['platform']}, "
        f"{m['cpus']} CPUs, Python {m['python']}; load average at start "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_start'])}, at end "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_end'])}.",
        "Times are wall-clock medians (p95 where given) on this machine, whatever else ran on it;"
        " the targets are ratios within this one run. A load average near or above the CPU "
        "count means other work shared the cores: absolute times are then inflated.",
        "",
    ]
    if "step" in res:
        s = res["step"]
        st, br, b, stretch = s["step_us"], s["package_breakdown_us"], s["builder"], s["stretch"]
        checks["1. step vs naive >= 10x"] = (
            s["ratio_naive_over_package"] >= TARGETS["step_vs_naive"]
        )
        checks["1. builder vs loop builder >= 10x (N = 3)"] = (
            b["N=3"]["ratio_loop_over_builder"] >= TARGETS["builder_vs_loop"]
        )
        checks["1. stretch: step <= 4x DAQP own time"] = (
            stretch["ratio_step_over_own_culled"] <= TARGETS["step_vs_daqp_own"]
        )
        lines += [
            "## 1. Whole closed-loop step at N = 3 (paper-encounter, daqp) vs the naive path",
            "",
            f"{s['scenario']}, {s['rounds']} rounds. The step is simulate's timed span (build, "
            "solve, apply, Euler, distances); the naive step (bench/baselines.py) is loop "
            "builder + fresh dense `qpsolvers.solve_qp(..., solver='daqp')` + Euler + record. "
            f"The package culls rows (on average {s['rows_mean']:.2f} rows present); the naive "
            f"builder keeps all {s['rows_cull_off']}. 'cull off' is the package with every row.",
            "",
            "| path | step median [us] | p95 [us] | round medians [us] | simulate() wall per "
            "step, incl. bookkeeping [us] |",
            "|---|---|---|---|---|",
        ]
        for k in ("package", "package_cull_off", "naive"):
            rounds = ", ".join(f"{v:.1f}" for v in s["step_us_round_medians"][k])
            lines.append(
                f"| {k} | {st[k]['median']:.1f} | {st[k]['p95']:.1f} | {rounds} | "
                f"{s['simulate_wall_us_per_step'][k]:.1f} |"
            )
        lines += [
            "",
            f"- ratio naive / package: **{s['ratio_naive_over_package']:.1f}x** "
            f"(worst round {s['ratio_naive_over_package_round_min']:.1f}x; against the package "
            f"with every row: {s['ratio_naive_over_package_cull_off']:.1f}x); target >= 10x: "
            f"**{verdict(checks['1. step vs naive >= 10x'])}**.",
            f"- same closed loop: max |q_naive - q_package| = "
            f"{s['trajectory_max_abs_diff_q']:.2g} rad, max |dq| difference "
            f"{s['trajectory_max_abs_diff_dq']:.2g} rad/s.",
            f"- package step breakdown (medians): build {br['build']:.1f} us, solve (wall) "
            f"{br['solve_wall']:.1f} us of which DAQP's own {br['daqp_own']:.2f} us, apply + "
            f"Euler + logging + distances {br['apply_euler_log_distances']:.1f} us.",
            "",
            "Anatomy of the package step (each piece timed alone on the recorded states, "
            "median per call; indented lines are parts of the line above):",
            "",
            "| piece | us |",
            "|---|---|",
            *(
                f"| {k.replace('  ', '&nbsp;&nbsp;')} | {fmt(v)} |"
                for k, v in s["anatomy_us"].items()
                if not k.endswith("_error")
            ),
            "",
            "Builder alone (Builder.assemble, cull on / off) vs the loop builder, on the recorded "
            "closed-loop states:",
            "",
            "| N | Builder [us] | Builder, cull off [us] | loop builder [us] | loop / Builder | "
            "loop / Builder cull off |",
            "|---|---|---|---|---|---|",
        ]
        for label, r in b.items():
            lines.append(
                f"| {label} ({r['rows_cull_off']} rows uncull) | {r['builder']['median']:.1f} | "
                f"{r['builder_cull_off']['median']:.1f} | {r['loop']['median']:.1f} | "
                f"{r['ratio_loop_over_builder']:.1f}x | "
                f"{r['ratio_loop_over_builder_cull_off']:.1f}x |"
            )
        lines += [
            "",
            f"Builder target (N = 3) >= 10x: "
            f"**{verdict(checks['1. builder vs loop builder >= 10x (N = 3)'])}**.",
            "",
            f"Stretch (step within 4x of DAQP's own solve time): DAQP reports "
            f"{stretch['daqp_own_us_culled']:.2f} us on the package's culled QPs "
            f"(step / own = {stretch['ratio_step_over_own_culled']:.0f}x) and "
            f"{stretch['daqp_own_us_full_cold']:.2f} us cold on the full "
            f"{s['rows_cull_off']}-row QP (step / that = "
            f"{stretch['ratio_step_over_own_full_cold']:.1f}x): "
            f"**{verdict(checks['1. stretch: step <= 4x DAQP own time'])}**.",
            "",
        ]
    if "overhead" in res:
        lines += [
            "## 2. Wrapper overhead: solve wall time vs the solver's own time",
            "",
            "A closed-loop sequence recorded once with daqp, replayed in order through one "
            "fresh instance of each backend (warm starts as configured). Medians after the "
            "warm-up. `ratio` = median wall / median own. `daqp-present-rows` is a bench "
            "prototype (bench/prototypes.py), not a package backend.",
            "",
        ]
        for label, o in res["overhead"].items():
            lines += [
                f"### {label}: {o['scenario']}, {o['qps']} QPs, {o['rows_mean']:.1f} rows "
                f"(of {o['candidates']} candidates), {o['active_mean']:.1f} active on average",
                "",
                f"The set of present rows changes on {100 * o['row_set_changed_fraction']:.1f}% "
                f"of the steps; the whole sequence uses {o['rows_union']} distinct rows of the "
                f"{o['candidates']} candidates the fixed-pattern workspaces hold.",
                "",
                "| backend | wall [us] | wall p95 [us] | own [us] | overhead [us] | ratio | "
                "usable | max abs x diff vs recorder |",
                "|---|---|---|---|---|---|---|---|",
            ]
            for r in o["backends"]:
                if "error" in r:
                    lines.append(f"| {r['backend']} | error: {r['error']} | | | | | | |")
                    continue
                lines.append(
                    f"| {r['backend']} | {r['wall_us_median']:.1f} | {r['wall_us_p95']:.1f} | "
                    f"{fmt(r['own_us_median'])} | {fmt(r['overhead_us_median'])} | "
                    f"{fmt(r['ratio_wall_over_own'])} | {r['usable_fraction']:.3f} | "
                    f"{r['x_max_abs_diff_vs_recorder']:.2g} |"
                )
            lines += [
                "",
                "Where the time goes, backends with ratio > 2 (cProfile own time per function; "
                "a compiled extension's method is charged to its Python caller, so DAQP is "
                "also taken apart by hand):",
                "",
            ]
            for r in o["backends"]:
                if r.get("where"):
                    top = "; ".join(
                        f"{w['where']} {100 * w['share']:.0f}% ({w['us_per_solve']:.1f} us)"
                        for w in r["where"][:4]
                    )
                    lines.append(f"- {r['backend']}: {top}")
                if r.get("pieces_us"):
                    parts = ", ".join(
                        f"{k.strip()} {fmt(v)} us"
                        for k, v in r["pieces_us"].items()
                        if not k.endswith("_error")
                    )
                    lines.append(f"- {r['backend']} by hand (medians per solve): {parts}")
                if r.get("own_exceeds_wall_steps") and r["own_exceeds_wall_steps"] > 0.5:
                    lines.append(
                        f"- {r['backend']}: its reported own time exceeds the wall time of the "
                        f"whole call on {100 * r['own_exceeds_wall_steps']:.0f}% of the steps: "
                        "the reported time is not a part of the call. (Clarabel 0.11.1: after "
                        "update(), solve_time still counts the setup phase of the solver's "
                        "construction; its print_timers shows setup + solve adding up to it.)"
                    )
            lines.append("")
    if "rnn" in res:
        r = res["rnn"]
        checks["3. rnn compiled vs numpy >= 20x per step"] = (
            r["ratio_step"] >= TARGETS["rnn_compiled_vs_numpy"]
        )
        checks["3. rnn per-step output <= 1e-10"] = (
            r["per_step_output_max_abs_diff"] <= TARGETS["rnn_output"]
        )
        checks["3. rnn trajectory <= 1e-6"] = (
            r["trajectory_max_abs_diff_q"] <= TARGETS["rnn_trajectory"]
        )
        lines += [
            "## 3. rnn: compiled kernel vs the numpy substep loop",
            "",
            f"{r['scenario']}, median {r['substeps_median']:.0f} substeps per step, "
            f"{r['rows_mean']:.2f} rows on average.",
            "",
            "| | compiled [us] | numpy [us] | ratio |",
            "|---|---|---|---|",
            f"| whole step | {r['step_us']['compiled']:.1f} | {r['step_us']['numpy']:.1f} | "
            f"{r['ratio_step']:.1f}x |",
            f"| backend solve | {r['solve_us']['compiled']:.1f} | {r['solve_us']['numpy']:.1f} | "
            f"{r['ratio_solve']:.1f}x |",
            f"| kernel alone | {r['kernel_us']['compiled']:.1f} | {r['kernel_us']['numpy']:.1f} | "
            f"{r['ratio_kernel']:.1f}x |",
            "",
            f"- per-step ratio >= 20x: "
            f"**{verdict(checks['3. rnn compiled vs numpy >= 20x per step'])}**",
            f"- same per-step output from the same state ({r['per_step_steps_compared']} steps, "
            f"x and lambda): max abs difference {r['per_step_output_max_abs_diff']:.2g} <= 1e-10:"
            f" **{verdict(checks['3. rnn per-step output <= 1e-10'])}** (the state replayed here "
            "matches the backend's own output to "
            f"{r['reconstruction_vs_backend_max_abs_diff']:.2g})",
            f"- same closed-loop trajectory: max |q_compiled - q_numpy| = "
            f"{r['trajectory_max_abs_diff_q']:.2g} rad <= 1e-6: "
            f"**{verdict(checks['3. rnn trajectory <= 1e-6'])}**",
            "",
        ]
    if "scaling" in res:
        lines += scaling_report(res["scaling"], checks)
    lines += ["## Summary", "", "| target | result |", "|---|---|"]
    lines += [f"| {k} | {verdict(v)} |" for k, v in checks.items()]
    lines.append("")
    return "\n".join(lines), {k: bool(v) for k, v in checks.items()}


def scaling_report(sres: dict, checks: dict) -> list[str]:
    table = pd.DataFrame(sres["table"])
    for c in scaling.COLUMNS:
        if c not in ("family", "scenario", "backend", "skipped"):
            table[c] = pd.to_numeric(table[c], errors="coerce")
    lines = [
        "## 4. Scale: step time against N (cull on)",
        "",
        f"{sres['steps']} steps per run, first {sres['warmup']} dropped; one run per (family, N,"
        f" backend). Median [us] (p95 in parentheses); '-' skipped (reasons below). Figures: "
        "figures/scaling.png (grid-N), figures/scaling-line.png (line-N); table: scaling.csv.",
        "",
    ]
    for family in table["family"].unique():
        t = table[table["family"] == family]
        sizes = sorted(t["n_robots"].unique())
        lines += [
            f"### {family}-N",
            "",
            "| backend | " + " | ".join(f"N={n}" for n in sizes) + " | slope 16-128 |",
            "|---|" + "---|" * (len(sizes) + 1),
        ]
        sl = {(r["family"], r["backend"]): r for r in sres["slopes"]}
        for spec in t["backend"].unique():
            cells = []
            for n in sizes:
                r = t[(t["backend"] == spec) & (t["n_robots"] == n)].iloc[0]
                med = r["step_us_median"]
                cells.append("-" if not np.isfinite(med) else f"{med:.0f} ({r['step_us_p95']:.0f})")
            s = sl[(family, spec)]
            rng = f" ({s['n_min']}-{s['n_max']})" if s["n_max"] not in (None, 128) else ""
            lines.append(f"| {spec} | " + " | ".join(cells) + f" | {fmt(s['slope'])}{rng} |")
        rows = t.groupby("n_robots")[["rows_mean", "candidates", "active_mean"]].max()
        if not (rows["active_mean"] > 0).any():
            lines += [
                "",
                f"No barrier row is active in these {family}-N runs (their first "
                f"{sres['steps']} steps): they time the evaluation of the present rows, "
                "not an active set.",
            ]
        lines += [
            "",
            "rows present / candidates / active (mean): "
            + ", ".join(
                f"N={n}: {r.rows_mean:.0f}/{r.candidates:.0f}/{r.active_mean:.1f}"
                for n, r in rows.iterrows()
            ),
            "",
        ]
    lines += [
        "Winners (smallest median step) among the package's backends, all / exact solvers "
        "only (the rnn in tracking mode is not exact: it returns its state after dt of "
        "network time, not the QP's minimiser):",
        "",
    ]
    win, win_exact = pd.DataFrame(sres["winners"]), pd.DataFrame(sres["winners_exact"])
    for family in win["family"].unique():
        a = win[win["family"] == family]
        e = win_exact[win_exact["family"] == family].set_index("n_robots")
        cells = [
            f"N={r.n_robots}: {r.backend} / "
            + (e.loc[r.n_robots, "backend"] if r.n_robots in e.index else "-")
            for r in a.itertuples()
        ]
        lines.append(f"- {family}-N: " + "; ".join(cells))
    lines.append("")
    for h in sres["headline"]:
        proto = h.get("prototype") or {}
        ok_t = h["step_us"] is not None and h["step_us"] < TARGETS["n64_step_ms"] * 1e3
        ok_s = (
            h["slope"] is not None and math.isfinite(h["slope"]) and h["slope"] < TARGETS["slope"]
        )
        checks[f"4. {h['family']}-64 fastest step < 2 ms ({h['backend']})"] = ok_t
        checks[f"4. {h['family']}-N slope < 1.3 ({h['backend']})"] = ok_s
        if h["exact_backend"] is not None and h["exact_backend"] != h["backend"]:
            ok_te = h["exact_step_us"] < TARGETS["n64_step_ms"] * 1e3
            ok_se = math.isfinite(h["exact_slope"]) and h["exact_slope"] < TARGETS["slope"]
            checks[f"4. {h['family']}-64 fastest exact solver < 2 ms ({h['exact_backend']})"] = (
                ok_te
            )
            checks[f"4. {h['family']}-N its slope < 1.3 ({h['exact_backend']})"] = ok_se
        lines.append(
            f"- {h['family']}-64: fastest {h['backend']} {fmt(h['step_us'])} us "
            f"(< 2000 us: **{verdict(ok_t)}**), its slope 16-128 {fmt(h['slope'])} "
            f"(< 1.3: **{verdict(ok_s)}**); fastest exact solver {h['exact_backend']} "
            f"{fmt(h['exact_step_us'])} us, slope {fmt(h['exact_slope'])}; the bench "
            f"prototype {proto.get('backend')} {fmt(proto.get('step_us'))} us, "
            f"slope {fmt(proto.get('slope'))}."
        )
    skipped = table[table["skipped"].fillna("") != ""]
    if len(skipped):
        lines += ["", "Skipped runs:", ""]
        for r in skipped.itertuples():
            lines.append(f"- {r.scenario} {r.backend}: {r.skipped}")
    lines.append("")
    return lines
