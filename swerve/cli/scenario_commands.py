"""The scenario commands: run (one episode on an engine) and list (the library)."""

from __future__ import annotations

from pathlib import Path

from swerve.control.controllers import CONTROLLERS
from swerve.scenarios.engines import ENGINES

from .common import EXIT_OK, fresh_folder, seed


def add_commands(commands) -> None:
    run = commands.add_parser("run", help="run a traffic scenario; writes summary.json, episode.npz, episode.mp4")
    run.add_argument("scenario", nargs="?", default="highway-obstacle", help="library name or TOML path (highway-obstacle)")
    run.add_argument("--backend", choices=ENGINES.names(), default="highway-env", help="traffic engine (highway-env)")
    run.add_argument("--seed", type=seed, help="traffic seed (the spec's traffic.seed)")
    run.add_argument("--controller", choices=CONTROLLERS.names(), help="override controller.kind")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a spec key (repeatable)")
    run.add_argument("--out", type=Path, help="output folder (a fresh one under ./runs/)")
    run.add_argument("--no-video", action="store_true", help="do not record episode.mp4")
    run.set_defaults(handler=run_scenario)

    listing = commands.add_parser("list", help="the scenario library, one line each")
    listing.set_defaults(handler=list_scenarios)


def verdict(summary: dict) -> str:
    """One phrase for the outcome of an episode."""
    if summary["backend_error"]:
        return f"STOPPED by the engine: {summary['backend_error']}"
    if summary["collided"]:
        return f"COLLISION with the {summary['collided_with']}"
    if summary["diverged"] or summary["lost_control"]:
        return f"ego {summary['ego_status'].upper()}"
    return "no collision"


def run_scenario(args):
    from swerve.scenarios.loader import load_scenario
    from swerve.scenarios.runner import run_episode

    overrides = list(args.set)
    if args.controller:
        overrides.append(f"controller.kind={args.controller}")
    spec = load_scenario(args.scenario, overrides)
    folder = fresh_folder(args.out, spec.name)
    result = run_episode(spec, args.backend, args.seed, folder, video=not args.no_video)
    s = result.summary
    verdict_text = verdict(s)
    clearance = s["min_clearance_obstacle_m"]
    lines = [
        f"{s['scenario']} on {s['backend']}, seed {s['seed']}, controller {s['controller']}: {verdict_text}",
        "  trigger    "
        + (
            f"at {s['trigger_time_s']:.2f} s, TTC {s['ttc_at_trigger_s']:.2f} s, side {s['side']}"
            if s["triggered"] and s["ttc_at_trigger_s"] is not None
            else (f"at {s['trigger_time_s']:.2f} s, side {s['side']}" if s["triggered"] else "none")
        ),
        "  obstacle   " + (f"closest {clearance:.2f} m" if clearance is not None else "none"),
        f"  tracking   max |lateral error| {s['max_lateral_error_m'] * 100:.1f} cm, rms {s['rms_lateral_error_m'] * 100:.1f} cm",
        f"  commands   max |steer| {s['max_abs_steer_rad']:.3f} rad, max |torque| {s['max_abs_torque_nm']:.0f} N m, "
        f"peak lateral acceleration {s['peak_lateral_accel_mps2']:.2f} m/s^2",
        f"  episode    {s['duration_s']:.2f} s simulated in {s['wall_time_s']:.1f} s; final lane {s['final_lane']}, "
        f"{s['final_speed_kmh']:.1f} km/h" + ("; left the road" if s["offroad"] else ""),
    ]
    print("\n".join(lines))
    for name in ("summary.json", "episode.npz", "episode.mp4"):
        if (folder / name).exists():
            print(f"wrote {folder / name}")
    return EXIT_OK


def list_scenarios(args):
    from swerve.scenarios.loader import library_names, load_scenario

    for name in library_names():
        print(f"{name:<24} {load_scenario(name).description}")
    return EXIT_OK


