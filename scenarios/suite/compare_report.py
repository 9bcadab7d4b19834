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


def markdown(result: dict) -> str:
    """Three tables: the paper case, robustness and coverage, cost."""
    controllers = result["controllers"]
    engines = result["options"]["engines"]
    lines = [
        f"Control {result['control_hz']} Hz, integration {result['integration_hz']} Hz; every law designed for the "
        f"nominal car; measured in {result['wall_time_s']:.0f} s.",
        "",
        "| controller | paper case | max lateral error | RMS lateral error | max heading error | "
        "peak steering rate | peak torque |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in controllers.items():
        c = r["paper_case"]["nominal"]
        lines.append(
            f"| {name} | {'converges' if c['converged'] else 'does not converge (' + c['status'] + ')'} | "
            f"{c['max_lateral_error_m'] * 100:.1f} cm | {c['rms_lateral_error_m'] * 100:.1f} cm | "
            f"{c['max_heading_error_rad'] * 1e3:.1f} mrad | {c['peak_steer_rate_radps']:.2f} rad/s | "
            f"{c['peak_torque_nm']:.0f} N m |"
        )
    robust = [p for p in PLANTS if p != "nominal"]
    lines += [
        "",
        "| controller | "
        + " | ".join(f"paper case, {p}" for p in robust)
        + " | RoA converged | RoA all-converged square | ISO 3888-2 highest speed | "
        + " | ".join(f"library, {e}" for e in engines)
        + " |",
        "|---|" + "---|" * (len(robust) + 3 + len(engines)),
    ]
    for name, r in controllers.items():
        roa, iso = r["roa"], r["iso3888_2"]
        speed = "none passed" if iso["highest_passed_kmh"] is None else f"{iso['highest_passed_kmh']:g} km/h"
        lines.append(
            f"| {name} | "
            + " | ".join(_case_cell(r["paper_case"][p]) for p in robust)
            + f" | {roa['converged_fraction']:.0%} of {roa['grid_points']}"
            f" | +-{roa['largest_converged_square_mps']:g} m/s"
            + f" | {speed} | "
            + " | ".join(_library_cell(r["library"].get(e, [])) for e in engines)
            + " |"
        )
    lines += [
        "",
        "| controller | design time | law call, median | law call, p99 | real-time margin | "
        "solver, median | solver, p99 | late or failed | compiled loop per step | law's share of it |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in controllers.items():
        cost = r["step_cost"]

        def us(key, cost=cost):
            return f"{cost[key]:.1f} us" if key in cost else "-"

        period_us = 1e6 / result["control_hz"]
        margin = (
            1.0 - cost["python_call_p99_us"] / period_us
        )  # what is left of the control period at the 99th percentile
        missed = f"{cost['late'] + cost['failures']} of {cost['ticks']}" if "ticks" in cost else "-"
        lines.append(
            f"| {name} | {r['design_time_s'] * 1e3:.0f} ms | {us('python_call_median_us')} | "
            f"{us('python_call_p99_us')} | "
            f"{margin:.0%} | {us('solver_median_us')} | {us('solver_p99_us')} | {missed} | "
            f"{us('compiled_loop_per_step_us')} | {us('compiled_law_per_step_us')} |"
        )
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
    """bars.png (the paper case), roa.png (the maps side by side), traces.png (lateral error against time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    controllers = result["controllers"]
    names = list(controllers)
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
        ax.bar(names, [controllers[n]["paper_case"]["nominal"][key] * scale for n in names], color="tab:blue")
        ax.set_title(label, fontsize=9)
        ax.tick_params(labelsize=8)
    fig.suptitle("paper case: 70 km/h, 6 m, dv0 = du0 = 0.3 m/s", fontsize=10)
    fig.tight_layout()
    written.append(folder / "bars.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(names), figsize=(3.0 * len(names), 3.1), squeeze=False)
    for ax, name in zip(axes[0], names):
        roa = controllers[name]["roa"]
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
        trace = controllers[name]["trace"]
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
