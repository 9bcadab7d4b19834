"""The paper's result figures (matplotlib, PNG): reference, slope sectors, LMI region, RoA, the 0.3/0.3 case."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from swerve.vehicle import SATURATION_NAMES  # noqa: E402

from .tracking import ClosedLoopRun  # noqa: E402


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def reference_figure(reference, path: Path) -> Path:
    """Reference trajectory (paper fig. "Reference trajectory"): path, steering, speed, heading."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 6))
    s, t = reference.states, reference.t
    axes[0, 0].plot(s[:, 5], s[:, 6])
    axes[0, 0].set(xlabel="x [m]", ylabel="y [m]", title="path")
    axes[0, 1].plot(t, np.degrees(reference.inputs[:, 0]))
    axes[0, 1].set(xlabel="t [s]", ylabel="steering [deg]", title="steering")
    axes[1, 0].plot(t, s[:, 0] * 3.6)
    axes[1, 0].set(xlabel="t [s]", ylabel="v [km/h]", title="longitudinal speed")
    axes[1, 1].plot(t, np.degrees(s[:, 7]), label="heading")
    axes[1, 1].plot(t, np.degrees(np.arctan2(s[:, 1], s[:, 0])), label="side slip")
    axes[1, 1].set(xlabel="t [s]", ylabel="[deg]", title="heading and side slip")
    axes[1, 1].legend()
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    return _save(fig, path)


def sector_figure(reference, slopes, paper_slopes, path: Path) -> Path:
    """Slope sectors of the six saturations along the reference (paper fig. "Slope sector")."""
    fig, axes = plt.subplots(2, 3, figsize=(12, 6))
    for k, ax in enumerate(axes.flat):
        h, sigma = reference.h[:, k], reference.sigma[:, k]
        span = np.array([h.min(), h.max()])
        centre = np.array([0.0, 0.0]) if k >= 2 else np.array([h.mean(), sigma.mean()])
        for slope, style in ((slopes[:, k].min(), ":"), (slopes[:, k].max(), ":"), (paper_slopes[k], "--")):
            ax.plot(span, centre[1] + slope * (span - centre[0]), style, color="gray", lw=1)
        ax.plot(h, sigma, ".", ms=2)
        ax.set(
            title=f"{SATURATION_NAMES[k]}: slope {slopes[:, k].min():.3f}-{slopes[:, k].max():.3f}",
            xlabel="h (unsaturated) [N]",
            ylabel="sigma(h) [N]",
        )
        ax.grid(True, alpha=0.3)
    return _save(fig, path)


def lmi_region_figure(vertex_poles, strip, trajectory_worst_real, path: Path) -> Path:
    """The LMI strip and the closed-loop poles of every vertex (paper fig. "LMI region")."""
    fig, (ax, ax_t) = plt.subplots(1, 2, figsize=(12, 4.5))
    left, right = strip
    ax.axvspan(left, right, color="tab:green", alpha=0.12, label=f"strip [{left:g}, {right:g}]")
    poles = np.concatenate([np.ravel(p) for p in vertex_poles])
    ax.plot(poles.real, poles.imag, "x", ms=3, label="vertex closed-loop poles")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set(xlabel="Re [1/s]", ylabel="Im [1/s]", title="LMI region and vertex poles")
    ax.set_xlim(min(left, poles.real.min()) * 1.1, 1.0)
    ax.legend(loc="upper left")
    ax.grid(True, alpha=0.3)
    t, worst = trajectory_worst_real
    ax_t.plot(t, worst)
    ax_t.axhline(right, ls="--", color="tab:green")
    ax_t.set(xlabel="t [s]", ylabel="max Re [1/s]", title="worst closed-loop pole of A~(t)+B~(t)K (full model)")
    ax_t.grid(True, alpha=0.3)
    return _save(fig, path)


def roa_figure(roa, path: Path) -> Path:
    """Empirical region of attraction (paper fig. "Empirical region of attraction")."""
    fig, ax = plt.subplots(figsize=(6, 5.5))
    ok = roa.converged
    ax.plot(roa.dv0[ok], roa.du0[ok], "o", color="tab:green", ms=4, label="converged")
    ax.plot(roa.dv0[~ok], roa.du0[~ok], "x", color="tab:red", ms=5, label="not converged")
    m = roa.largest_converged_square_mps
    if m > 0:
        ax.add_patch(plt.Rectangle((-m, -m), 2 * m, 2 * m, fill=False, ls="--", label=f"all converged: +-{m:g} m/s"))
    ax.add_patch(plt.Rectangle((-0.4, -0.64), 0.8, 1.28, fill=False, color="k", label="paper: 0.4 x 0.64 m/s"))
    ax.set(xlabel="dv0 [m/s]", ylabel="du0 [m/s]", title=f"region of attraction ({roa.converged_fraction:.0%})")
    ax.legend(loc="lower left", fontsize=8)
    ax.set_aspect("equal")
    return _save(fig, path)


def case_figures(run: ClosedLoopRun, folder: Path, stem: str = "case") -> list[Path]:
    """Commands, position/attitude errors and dynamic-state errors of one closed-loop run."""
    t, err, cmd = run.t, run.errors, run.commands
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for ax, k, label in zip(axes, range(3), ("steering [deg]", "tau_f [N m]", "tau_r [N m]")):
        ax.plot(t[:-1], np.degrees(cmd[:, k]) if k == 0 else cmd[:, k])
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("commands")
    paths = [_save(fig, folder / f"{stem}_commands.png")]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for ax, k, label in zip(axes, (5, 6, 7), ("x_L [m]", "y_L [m]", "dpsi [deg]")):
        ax.plot(t, np.degrees(err[:, k]) if k == 7 else err[:, k])
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("position and attitude errors")
    paths.append(_save(fig, folder / f"{stem}_pose_errors.png"))
    fig, axes = plt.subplots(5, 1, figsize=(9, 9), sharex=True)
    labels = ("dv [m/s]", "du [m/s]", "dr [rad/s]", "domega_f [rad/s]", "domega_r [rad/s]")
    for ax, k, label in zip(axes, range(5), labels):
        ax.plot(t, err[:, k])
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("dynamic-state errors")
    paths.append(_save(fig, folder / f"{stem}_state_errors.png"))
    return paths
