"""The shoot-out's table (Markdown) and figures (PNG) from `compare.compare`'s result."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swerve.scenarios.suite.compare import PLANTS


def _case_cell(case: dict) -> str:
    if not case["converged"]:
        return (
            f"{case['status']}, not converged"
            if case["status"] != "ran"
            else f"not converged ({case['max_lateral_error_m'] * 100:.1f} cm)"
        )
    return f"{case['max_lateral_error_m'] * 100:.1f} cm"


def _library_cell(runs: list) -> str:
    return f"{sum(r['passed'] for r in runs)}/{len(runs)}"


def _rows(controllers: dict):
    """(label, record) of every measured variant: each controller as shipped, then tuned when it was."""
    for name, record in controllers.items():
        yield name, record
        if "tuned" in record:
            yield f"{name}, tuned", record["tuned"]


def _verified_cell(gate: dict | None) -> str:
    if gate is None:
        return "-"
    return "verified" if gate["passed"] else "unverified"


def _speed_cell(speed) -> str:
    return "none" if speed is None else f"{speed:g} km/h"


def _iso_cells(iso: dict) -> list[str]:
    cells = []
    for ok, verified in zip(iso["passed"], iso.get("verified") or [None] * len(iso["passed"])):
        if not ok:
            cells.append("fails")
        elif verified is None:
            cells.append("passes")
        else:
            cells.append("passes, verified" if verified else "passes, unverified")
    return cells


def _tuning_cell(record: dict) -> str:
    """The tuning's objective, shipped -> tuned (`swerve.scenarios.suite.tune.tune`'s record), or why there is none."""
    if "error" in record:
        return f"not tuned: {record['error']}"
    if record.get("given"):
        return "given (--tuned)"
    if record.get("note"):
        return record["note"]

    def score(trial):
        found = trial.get("score")
        return f"failed ({trial.get('reason')})" if found is None else f"{found['converged']}/{found['of']}"

    return f"{score(record['shipped'])} -> {score(record['best'])} (candidate {record['best']['candidate']})"


def markdown(result: dict) -> str:
    """The tables: the paper case, robustness and coverage, ISO 3888-2 per speed, tuning, cost; the rule above."""
    controllers = result["controllers"]
    engines = result["options"]["engines"]
    lines = [
        f"Control {result['control_hz']} Hz, integration {result['integration_hz']} Hz; every law designed for the "
        f"nominal car; measured in {result['wall_time_s']:.0f} s.",
        "",
        result.get("rule", ""),
        "",
        "| controller | paper case | max lateral error | RMS lateral error | max heading error | "
        "peak steering rate | peak torque |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, r in _rows(controllers):
        c = r["paper_case"]["nominal"]
        lines.append(
            f"| {label} | {'converges' if c['converged'] else 'does not converge (' + c['status'] + ')'} | "
            f"{c['max_lateral_error_m'] * 100:.1f} cm | {c['rms_lateral_error_m'] * 100:.1f} cm | "
            f"{c['max_heading_error_rad'] * 1e3:.1f} mrad | {c['peak_steer_rate_radps']:.2f} rad/s | "
            f"{c['peak_torque_nm']:.0f} N m |"
        )
    robust = [p for p in PLANTS if p != "nominal"]
    lines += [
        "",
        "| controller | "
        + " | ".join(f"paper case, {p}" for p in robust)
        + " | RoA converged | RoA all-converged square | gate, paper case | ISO 3888-2 highest speed, ungated"
        + " | ISO 3888-2 highest speed, verified | "
        + " | ".join(f"library, {e}" for e in engines)
        + " |",
        "|---|" + "---|" * (len(robust) + 5 + len(engines)),
    ]
    for label, r in _rows(controllers):
        roa, iso = r["roa"], r["iso3888_2"]
        library = r.get("library") or {}
        lines.append(
            f"| {label} | "
            + " | ".join(_case_cell(r["paper_case"][p]) for p in robust)
            + f" | {roa['converged_fraction']:.0%} of {roa['grid_points']}"
            f" | +-{roa['largest_converged_square_mps']:g} m/s"
            + f" | {_verified_cell(r.get('gate'))}"
            + f" | {_speed_cell(iso['highest_passed_kmh'])} | {_speed_cell(iso.get('highest_verified_kmh'))} | "
            + " | ".join(_library_cell(library[e]) if e in library else "-" for e in engines)
            + " |"
        )
    speeds = result["options"]["iso_speeds_kmh"]
    lines += [
        "",
        "ISO 3888-2 on highway-env, every controller ungated; each passed speed gated from the highest down to the "
        "first verified one (a speed below it is not gated):",
        "",
        "| controller | " + " | ".join(f"{speed:g} km/h" for speed in speeds) + " |",
        "|---|" + "---|" * len(speeds),
    ]
    for label, r in _rows(controllers):
        lines.append(f"| {label} | " + " | ".join(_iso_cells(r["iso3888_2"])) + " |")
    tuned = {name: r["tuning"] for name, r in controllers.items() if "tuning" in r}
    if tuned:
        lines += [
            "",
            "Tuning, the same budget and objective for every controller (converged runs of the tuning grid and the "
            "three other cars; candidate 0 is the controller as shipped):",
            "",
            "| controller | converged, shipped -> tuned | parameters tuned |",
            "|---|---|---|",
        ]
        for name, record in tuned.items():
            options = controllers[name].get("tuned", {}).get("options") or {}
            shown = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in options.items())
            lines.append(f"| {name} | {_tuning_cell(record)} | {shown or 'as shipped'} |")
    lines += [
        "",
        "| controller | design time | law call, median | law call, p99 | real-time margin | "
        "solver, median | solver, p99 | late or failed | compiled loop per step | law's share of it |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, r in _rows(controllers):
        cost = r["step_cost"]

        def us(key, cost=cost):
            return f"{cost[key]:.1f} us" if key in cost else "-"

        period_us = 1e6 / result["control_hz"]
        margin = (
            1.0 - cost["python_call_p99_us"] / period_us
        )  # what is left of the control period at the 99th percentile
        missed = f"{cost['late'] + cost['failures']} of {cost['ticks']}" if "ticks" in cost else "-"
        lines.append(
            f"| {label} | {r['design_time_s'] * 1e3:.0f} ms | {us('python_call_median_us')} | "
            f"{us('python_call_p99_us')} | "
            f"{margin:.0%} | {us('solver_median_us')} | {us('solver_p99_us')} | {missed} | "
            f"{us('compiled_loop_per_step_us')} | {us('compiled_law_per_step_us')} |"
        )
    gate_failures = []
    for label, r in _rows(controllers):
        gate = r.get("gate")
        if gate is not None and not gate["passed"]:
            gate_failures.append(f"- {label}, paper case: {'; '.join(gate['failed'][:4])}")
        iso = r["iso3888_2"]
        for speed, checked in zip(iso["speeds_kmh"], iso.get("gates") or []):
            if checked is not None and not checked["passed"]:
                gate_failures.append(f"- {label}, ISO 3888-2 at {speed:g} km/h: {'; '.join(checked['failed'][:4])}")
    if gate_failures:
        lines += ["", "Gates that failed (the first checks named):", "", *gate_failures]
    left_out = {}  # speed -> the cars the friction-aware family left out there (the same for every controller)
    for _, r in _rows(controllers):
        for speed, checked in zip(r["iso3888_2"]["speeds_kmh"], r["iso3888_2"].get("gates") or []):
            if checked is not None and checked.get("family_excluded"):
                left_out[speed] = checked["family_excluded"]
    if left_out:
        lines += ["", "Cars the gate's friction-aware family left out (their mu g below the reference's peak):", ""]
        lines += [
            f"- ISO 3888-2 at {speed:g} km/h: {', '.join(car['plant'] for car in cars)} ({cars[0]['reason']})"
            for speed, cars in sorted(left_out.items())
        ]
    failures = [
        (name, e, run)
        for name, r in controllers.items()
        for e, runs in r["library"].items()
        for run in runs
        if not run["passed"]
    ]
    if failures:
        lines += ["", "Library runs that failed:", ""]
        lines += [
            f"- {name} on {e}: {run['scenario']} (seed {run['seed']}): {run['verdict']}" for name, e, run in failures
        ]
    not_measured = result.get("not_measured") or {}
    if not_measured:
        lines += ["", "Controllers that could not be measured (left out of the tables):", ""]
        lines += [f"- {name}: {reason}" for name, reason in not_measured.items()]
    return "\n".join(lines) + "\n"


def figures(result: dict, folder: Path) -> list[Path]:
    """bars.png (the paper case), roa.png (the maps side by side), traces.png (lateral error against time);
    each controller as shipped and, when tuned, as tuned."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = dict(_rows(result["controllers"]))  # label -> record: as shipped and tuned
    names = list(rows)
    written = []
    if not names:  # none measured: nothing to draw
        return written
    columns = [
        ("max_lateral_error_m", "max |lateral error| [cm]", 100.0),
        ("rms_lateral_error_m", "RMS lateral error [cm]", 100.0),
        ("max_heading_error_rad", "max |heading error| [mrad]", 1e3),
        ("peak_steer_rate_radps", "peak steering rate [rad/s]", 1.0),
        ("peak_torque_nm", "peak |torque| [N m]", 1.0),
    ]
    fig, axes = plt.subplots(1, len(columns), figsize=(3.2 * len(columns), 3.2))
    for ax, (key, label, scale) in zip(axes, columns):
        ax.bar(names, [rows[n]["paper_case"]["nominal"][key] * scale for n in names], color="tab:blue")
        ax.set_title(label, fontsize=9)
        ax.tick_params(labelsize=8)
        ax.tick_params(axis="x", labelrotation=60)
    fig.suptitle("paper case: 70 km/h, 6 m, dv0 = du0 = 0.3 m/s", fontsize=10)
    fig.tight_layout()
    written.append(folder / "bars.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(names), figsize=(3.0 * len(names), 3.1), squeeze=False)
    for ax, name in zip(axes[0], names):
        roa = rows[name]["roa"]
        ok = np.array(roa["converged"], dtype=bool)
        dv0, du0 = np.array(roa["dv0"]), np.array(roa["du0"])
        ax.scatter(dv0[ok], du0[ok], c="tab:green", s=18, label="converged")
        ax.scatter(dv0[~ok], du0[~ok], c="tab:red", marker="x", s=18, label="not")
        ax.set_title(f"{name}: {roa['converged_fraction']:.0%}", fontsize=9)
        ax.set_xlabel("dv0 [m/s]", fontsize=8)
        ax.set_aspect("equal")
    axes[0][0].set_ylabel("du0 [m/s]", fontsize=8)
    fig.tight_layout()
    written.append(folder / "roa.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for name in names:
        trace = rows[name]["trace"]
        ax.plot(trace["t_s"], np.array(trace["lateral_error_m"]) * 100, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("lateral error [cm]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    written.append(folder / "traces.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    return written
