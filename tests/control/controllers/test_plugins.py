"""The plug-in controller API: the example package through its entry point and by path, the containment, the CLI.

The example package (examples/swerve-pure-pursuit) is loaded without pip: its
src/ goes on sys.path beside a generated `*.dist-info` holding what pip would
write from its pyproject.toml (METADATA, entry_points.txt), then
`CONTROLLERS.refresh()` reads the entry points again.
"""

from __future__ import annotations

import hashlib
import inspect
import math
import os
import pickle
import re
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from swerve.control.controllers import CONTROLLERS, Controller, ControllerRef, resolve_controller
from swerve.control.controllers.contained import ContainedController, ContainedLaw, ControllerFault, contain
from swerve.control.controllers.lpv import LpvController
from swerve.control.laws import Law, StaticGainLaw
from swerve.control.reference import ManeuverSpec, reference_maneuver, straight_reference
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import STEER, TAU_F, TAU_R, V, X, Y

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").is_file())
EXAMPLES = ROOT / "examples"
PACKAGE = EXAMPLES / "swerve-pure-pursuit"
SRC = PACKAGE / "src"
PROJECT = tomllib.loads((PACKAGE / "pyproject.toml").read_text())["project"]
ENTRY_POINTS = PROJECT["entry-points"]["swerve.controllers"]


@pytest.fixture
def installed(example_plugin):
    """The example package 'installed' (conftest `example_plugin`); the site folder of its dist-info."""
    return Path(example_plugin[0])


def test_the_example_package_declares_the_entry_point_the_brief_names():
    assert ENTRY_POINTS == {"pure-pursuit": "swerve_pure_pursuit:PurePursuitController"}
    assert "swerve" in PROJECT["dependencies"]
    build = tomllib.loads((PACKAGE / "pyproject.toml").read_text())["build-system"]
    assert build["build-backend"] == "setuptools.build_meta"


def test_the_example_loads_through_its_entry_point_and_by_path(installed):
    assert "pure-pursuit" in CONTROLLERS.plugin_names() and "pure-pursuit" in CONTROLLERS.names()
    cls = CONTROLLERS.get("pure-pursuit")
    assert issubclass(cls, Controller) and cls.name == "pure-pursuit"
    assert CONTROLLERS.get("swerve_pure_pursuit:PurePursuitController") is cls
    origin = CONTROLLERS.origin("pure-pursuit")
    assert origin == {
        "selected": "entry point",
        "path": "swerve_pure_pursuit:PurePursuitController",
        "distribution": {"name": PROJECT["name"], "version": PROJECT["version"]},
    }
    assert CONTROLLERS.origin("swerve_pure_pursuit:PurePursuitController")["selected"] == "path"
    assert CONTROLLERS.origin("lpv") == {
        "selected": "built-in",
        "path": "swerve.control.controllers.lpv:LpvController",
        "distribution": None,
    }
    # identity: the class's source file and its SHA-256, computed here from the file itself
    source = SRC / "swerve_pure_pursuit" / "__init__.py"
    identity = resolve_controller("pure-pursuit").identity
    assert Path(identity["source_file"]).resolve() == source.resolve()
    assert identity["source_sha256"] == hashlib.sha256(source.read_bytes()).hexdigest()
    assert identity["name"] == "pure-pursuit" and identity["distribution"]["version"] == PROJECT["version"]


def test_an_entry_point_that_takes_a_built_in_name_is_ignored_and_listed(tmp_path, dist_info_writer):
    site = tmp_path / "site"
    dist_info_writer(site, "sneaky", "1.0", {"lpv": "swerve_pure_pursuit:PurePursuitController", "mine": "os:path"})
    sys.path.insert(0, str(site))
    CONTROLLERS.refresh()
    try:
        assert CONTROLLERS.get("lpv") is LpvController
        assert CONTROLLERS.shadowed == ("lpv = swerve_pure_pursuit:PurePursuitController",)
        assert CONTROLLERS.names().count("lpv") == 1 and "mine" in CONTROLLERS.plugin_names()
        with pytest.raises(ValueError, match=r"^controller 'mine' \(os:path\) is not a subclass of .*Controller$"):
            CONTROLLERS.get("mine")
        helped = _help("run")
        # "plug-ins (mine, pure-pursuit)" when the example is pip-installed too (README, "Testing your own controller")
        assert re.search(r"installedplug-ins?\(([^)]*,)?mine[,)]", helped), helped
        assert (
            _squeezed("ignored, their name is a built-in one: lpv = swerve_pure_pursuit:PurePursuitController")
            in helped
        )
    finally:
        sys.path.remove(str(site))
        CONTROLLERS.refresh()
    assert CONTROLLERS.shadowed == () and "mine" not in CONTROLLERS.names()


# -- resolution: a name becomes one ControllerRef, made once ---------------------------------------


def builtin_problems(registry) -> list[str]:
    """What is wrong with the built-in entries of `registry`: each must load a
    `Controller` subclass whose `name` is its own.
    """
    problems = []
    for name in registry.builtin_names():
        try:
            cls = registry.get(name)
        except ValueError as error:
            problems.append(str(error))
            continue
        if getattr(cls, "name", None) != name:
            problems.append(f"{name}: {cls.__module__}.{cls.__qualname__}.name is {getattr(cls, 'name', None)!r}")
    return problems


def test_every_built_in_resolves_to_a_controller_of_its_own_name():
    from swerve.common.registry import Registry

    # negative control: the check finds a class registered under another's name and a class that is no controller
    planted = Registry(
        "controller",
        {"lpv": "swerve.control.controllers.stanley:StanleyController", "odd": "json:JSONDecoder"},
        base="swerve.control.controllers.base:Controller",
    )
    found = builtin_problems(planted)
    assert len(found) == 2 and "StanleyController.name is 'stanley'" in found[0] and "is not a subclass" in found[1]
    assert builtin_problems(CONTROLLERS) == []
    assert len(CONTROLLERS.builtin_names()) >= 2  # the list is the registry's: nothing here names them
    for name in CONTROLLERS.builtin_names():
        ref = resolve_controller(name)
        assert (ref.name, ref.cls, ref.selected, ref.distribution) == (name, CONTROLLERS.get(name), "built-in", None)
        assert (
            ref.builtin
            and ref.path == f"{ref.cls.__module__}:{ref.cls.__qualname__}" == CONTROLLERS.origin(name)["path"]
        )
        assert ref.cls.__module__.startswith("swerve.control.controllers.") and issubclass(ref.cls, Controller)


def _package_sha256_as_recorded(cls) -> str | None:
    """A controller's package hash by the rule the summaries have recorded since
    it was introduced (docs/controller-api.md).
    """
    if cls.__module__.split(".")[0] == "swerve":
        return None
    top = sys.modules[cls.__module__.split(".")[0]]
    if getattr(top, "__path__", None):
        files = [
            (Path(f), p) for f in top.__path__ for p in sorted(Path(f).rglob("*.py")) if "__pycache__" not in p.parts
        ]
    else:
        files = [(Path(top.__file__).parent, Path(top.__file__))]
    digest = hashlib.sha256(f"{cls.__module__}:{cls.__qualname__}\n".encode())
    for folder, path in files:
        digest.update(f"{path.relative_to(folder).as_posix()}\n".encode() + hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def test_a_ref_records_the_identity_the_summaries_always_recorded(installed):
    import json

    from swerve.common import provenance
    from swerve.scenarios.suite.campaign import campaign_from_dict

    names = [
        *CONTROLLERS.builtin_names(),
        "pure-pursuit",
        "swerve_pure_pursuit:PurePursuitController",
        "broken_controllers:ReturnNan",
    ]
    for name in names:
        cls = CONTROLLERS.get(name)
        source = inspect.getsourcefile(cls)
        expected = {
            "name": name,
            **CONTROLLERS.origin(name),
            "source_file": source,
            "source_sha256": hashlib.sha256(Path(source).read_bytes()).hexdigest(),
            "package_sha256": _package_sha256_as_recorded(cls),
        }
        # the same keys in the same order: summary.json and the JUnit properties are written in this order
        assert json.dumps(resolve_controller(name).identity) == json.dumps(expected), name
    assert resolve_controller("pure-pursuit").identity["distribution"] == {
        "name": PROJECT["name"],
        "version": PROJECT["version"],
    }
    # a campaign identity of a built-in controller: the documented document, the name as given, no controller_code
    campaign = campaign_from_dict({"scenarios": ["highway-obstacle"], "controllers": list(CONTROLLERS.builtin_names())})
    for episode in campaign.episodes():
        spec = episode.spec()
        document = {
            "spec": spec.to_dict(),
            "seed": episode.seed,
            "engine": episode.engine,
            "controller": episode.controller.name,
            "software": provenance.software_identity(),
        }
        text = json.dumps(document, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
        assert episode.identity == hashlib.sha256(text.encode()).hexdigest(), episode.controller.name


def test_a_name_that_does_not_resolve_is_one_line(tmp_path, monkeypatch):
    (tmp_path / "raises_on_import.py").write_text("raise RuntimeError('no licence server\\nsecond line')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "raises_on_import", raising=False)
    available = CONTROLLERS.describe()
    for name, message in [
        ("pure-persuit", f"unknown controller 'pure-persuit' (available: {available})"),
        (5, f"unknown controller 5 (available: {available})"),
        (None, f"unknown controller None (available: {available})"),
        (
            "no_such_module:Thing",
            "cannot load controller 'no_such_module:Thing' from no_such_module:Thing: ModuleNotFoundError: ",
        ),
        (
            "raises_on_import:Mine",
            "cannot load controller 'raises_on_import:Mine' from raises_on_import:Mine: "
            "RuntimeError: no licence server",
        ),
        (
            "json:JSONDecoder",
            "controller 'json:JSONDecoder' (json:JSONDecoder) is not a subclass of "
            "swerve.control.controllers.base.Controller",
        ),
    ]:
        with pytest.raises(ValueError) as caught:
            resolve_controller(name)
        assert str(caught.value).startswith(message) and "\n" not in str(caught.value), caught.value


def test_a_ref_is_resolved_once_then_passed_as_it_is(counted_controller):
    import copy
    import dataclasses

    from swerve.scenarios.world.loader import load_scenario

    ref = resolve_controller(counted_controller.path)
    # resolved in a child process: imported, looked up and hashed there, not here
    assert counted_controller.count("import", here=False) == 1 and counted_controller.count("lookup", here=False) == 1
    assert counted_controller.count("import", here=True) == 0 and counted_controller.module not in sys.modules
    assert ref.package_sha256 is not None and ref.source_file.endswith("counted_controller.py")
    assert (
        isinstance(ref, ControllerRef) and ref.selected == "path" and ref.cls.name == "counted" and str(ref) == ref.name
    )
    assert counted_controller.count("import", here=True) == 1  # imported here on first use of its class
    assert resolve_controller(ref) is ref  # an object already resolved is passed through untouched
    with pytest.raises(dataclasses.FrozenInstanceError):
        ref.name = "other"
    first = ref.identity
    first["name"] = "changed"  # a new dict each call: what one reader does to it, the next does not see
    assert ref.identity["name"] == counted_controller.path and ref.package_sha256 == ref.identity["package_sha256"]
    for twin in (pickle.loads(pickle.dumps(ref)), copy.deepcopy(ref)):  # a worker's copy: the class by reference
        assert twin == ref and twin.cls is ref.cls and twin.identity == ref.identity
    # a scenario given the ref keeps it; its data holds the name only
    spec = load_scenario("highway-obstacle", ["ego.speed_kmh=60"], controller=ref)
    assert (
        spec.controller.ref is ref
        and spec.controller.kind == ref.name
        and spec.to_dict()["controller"] == {"kind": ref.name}
    )
    assert dataclasses.replace(spec, duration_s=5.0).controller.ref is ref
    assert counted_controller.count("lookup", here=False) == 1
    # a spec that names it in its data resolves it in its validation, once (in a second child)
    named = load_scenario("highway-obstacle", [f'controller.kind="{ref.name}"'])
    assert (
        named.controller == spec.controller
        and named.controller.ref == ref
        and named.controller.ref is named.controller.ref
    )
    assert counted_controller.count("lookup", here=False) == 2 and counted_controller.count("import", here=True) == 1


def test_each_command_resolves_its_controller_once(counted_controller, capsys, tmp_path):
    import json
    import xml.etree.ElementTree as ET

    from swerve.cli import build_parser
    from swerve.scenarios.suite.campaign import campaign_from_dict

    path = counted_controller.path
    short = ["--set", "duration_s=2", "--set", "acceptance.min_clearance_m=off"]  # 2 s: before the obstacle appears
    commands = {
        "maneuver": ["maneuver", "--controller", path, "--out", str(tmp_path / "maneuver")],
        "run": ["run", "--controller", path, *short, "--no-video", "--out", str(tmp_path / "run")],
        "test": [
            "test",
            "--controller",
            path,
            *short,
            "--videos",
            "none",
            "--junit",
            str(tmp_path / "junit.xml"),
            "--out",
            str(tmp_path / "test"),
        ],
    }
    for command, argv in commands.items():
        counted_controller.reset()
        status, err = _main(argv, capsys)
        assert status == 0, (command, err)
        # one look-up in the child that resolves the name, one where it runs: in this process for maneuver
        # and run, in the child process of its runs for test, which never imports it here
        assert counted_controller.count("lookup", here=False) == (1 if command != "test" else 2), command
        assert counted_controller.count("lookup", here=True) == (1 if command != "test" else 0), command
    assert counted_controller.count("import", here=True) == 0  # imported here by the first command only
    maneuver = json.loads((tmp_path / "maneuver" / "summary.json").read_text())
    run = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert maneuver["controller_identity"] == run["controller_identity"] == resolve_controller(path).identity
    assert run["overrides"] == ["duration_s=2", "acceptance.min_clearance_m=off", f"controller.kind={path}"]  # as asked
    properties = {p.get("name"): p.get("value") for p in ET.parse(tmp_path / "junit.xml").iter("property")}
    assert properties[f"controller.{path}.path"] == path and properties[f"controller.{path}.selected"] == "path"
    assert properties[f"controller.{path}.package_sha256"] == run["controller_identity"]["package_sha256"]
    # compare's --controllers and a campaign's controllers: one look-up each, however many runs they expand to
    counted_controller.reset()
    parsed = build_parser().parse_args(["compare", "--controllers", f"lpv,{path}"])
    assert [c.name for c in parsed.controllers] == ["lpv", path] and counted_controller.count("lookup") == 1
    counted_controller.reset()
    campaign = campaign_from_dict({"scenarios": ["highway-obstacle", "cut-in"], "controllers": [path], "seeds": [0, 1]})
    specs = [episode.spec() for episode in campaign.episodes()]
    assert len(specs) == 4 and all(spec.controller.ref is campaign.controllers[0] for spec in specs)
    assert counted_controller.count("lookup") == 1


# -- the pure-pursuit law's rules, from the physics (its module docstring) ------------------------


def test_pure_pursuit_look_ahead_and_gains_follow_from_the_car(installed):
    import swerve_pure_pursuit as pp

    params = VehicleParams()
    v = 70.0 / 3.6
    c = 2.0 * params.c_alpha  # per axle
    t_lat = 2.0 / (2 * c / (params.mass * v) + (params.lf**2 + params.lr**2) * c / (params.yaw_inertia * v))
    assert pp.lateral_time_constant(v, params) == pytest.approx(t_lat, rel=1e-12)
    assert t_lat == pytest.approx(0.102, abs=0.0005)  # the figure its README states
    reference = straight_reference(v, params, duration_s=3.0, dt_s=1e-3)
    law = pp.PurePursuitController().design(reference, params)
    assert law.static_gain is None and law.lookahead_s == pytest.approx(10 * t_lat)
    assert law.identity["lookahead_m"] == pytest.approx(10 * t_lat * v)
    mass_radius = params.mass * params.wheel_radius
    assert (law.kv, law.ks) == pytest.approx((2 * mass_radius / law.lookahead_s, mass_radius / law.lookahead_s**2))


def test_pure_pursuit_is_the_feed_forward_on_the_reference_and_the_linear_pursuit_off_it(installed):
    import swerve_pure_pursuit as pp

    params = VehicleParams()
    reference = reference_maneuver(ManeuverSpec(speed_kmh=70.0, dt_s=1e-3), params)
    law = pp.PurePursuitController().design(reference, params)
    shift = np.zeros(8)
    shift[[X, Y]] = 512.0, 6.0  # the episode places the reference on the road
    for k in (0, 1500, 3000, 5999):
        placed = reference.states[k] + shift
        command = law.command(reference.t[k], placed.copy(), placed, reference.inputs[k])
        assert command == pytest.approx(reference.inputs[k], abs=1e-12)
    # off a straight reference by e to the left: the linear pure pursuit steers right by 2 L e / l^2
    straight = straight_reference(70.0 / 3.6, params, duration_s=3.0, dt_s=1e-3)
    law = pp.PurePursuitController().design(straight, params)
    state = straight.states[100].copy()
    state[Y] += 0.05
    distance = straight.states[100, V] * law.lookahead_s
    steer = law.command(straight.t[100], state, straight.states[100], straight.inputs[100])[STEER]
    assert steer - straight.inputs[100, STEER] == pytest.approx(-2 * params.wheelbase * 0.05 / distance**2, rel=0.01)
    # faster than the reference: it brakes, shared as the static loads
    state = straight.states[100].copy()
    state[V] += 1.0
    command = law.command(straight.t[100], state, straight.states[100], straight.inputs[100])
    extra = command - straight.inputs[100]
    assert extra[TAU_F] < 0 and extra[TAU_R] < 0
    assert extra[TAU_F] / (extra[TAU_F] + extra[TAU_R]) == pytest.approx(params.lr / params.wheelbase)
    assert extra[TAU_F] + extra[TAU_R] == pytest.approx(-law.kv * 1.0)


# -- the containment ---------------------------------------------------------------------------


class _Law(Law):
    def __init__(self, behaviour, identity=None):
        self.behaviour = behaviour
        self.identity = identity if identity is not None else {"by": "test"}

    def command(self, time_s, state, reference_state, reference_input):
        return self.behaviour(time_s)


def _broken_user_code(time_s):
    return {"a": 1}["b"]  # KeyError, from "user code" in this file


def test_a_contained_law_turns_every_failure_into_a_controller_fault():
    x, u = np.zeros(8), np.zeros(3)
    law = ContainedLaw(_Law(_broken_user_code), "mine")
    with pytest.raises(ControllerFault) as caught:
        law.command(0.25, x, x, u)
    fault = caught.value
    assert (fault.controller, fault.phase, fault.time_s, fault.message) == ("mine", "command", 0.25, "KeyError: 'b'")
    assert fault.traceback.startswith("Traceback (most recent call last):") and "contained.py" not in fault.traceback
    assert (
        '{"a": 1}["b"]' in fault.traceback
        and fault.where == f"{__file__}:{inspect.getsourcelines(_broken_user_code)[1] + 1}"
    )
    assert pickle.loads(pickle.dumps(fault)).to_dict(1.0) == fault.to_dict(1.0)
    for wrong in ([0.0, math.nan, 0.0], [0.0, 0.0], "steer", None, [[0.0, 0.0, 0.0]], [0.0, math.inf, 1.0]):
        with pytest.raises(ControllerFault, match=r"returned .*; expected 3 finite numbers") as caught:
            ContainedLaw(_Law(lambda t, wrong=wrong: wrong), "mine").command(0.5, x, x, u)
        assert caught.value.traceback is None and caught.value.where.endswith(
            f":{inspect.getsourcelines(_Law.command)[1]}"
        )
    good = ContainedLaw(_Law(lambda t: (0.01, 100, -50)), "mine")
    assert good.command(0.0, x, x, u).tolist() == [0.01, 100.0, -50.0] and good.calls == 1
    assert good.identity == {"controller": "mine", "by": "test"} and good.static_gain is None
    with pytest.raises(ControllerFault, match="identity is not JSON-ready"):
        ContainedLaw(_Law(None, {"object": object()}), "mine")
    with pytest.raises(ControllerFault, match="identity is list, not a dict"):
        ContainedLaw(_Law(None, []), "mine")


def test_a_static_gain_is_checked_and_forwarded_so_that_it_runs_compiled():
    gain = np.arange(24.0).reshape(3, 8)
    law = ContainedLaw(StaticGainLaw(gain, {"controller": "x"}), "x")
    assert np.array_equal(law.static_gain, gain) and not law.static_gain.flags.writeable
    bad = StaticGainLaw(gain)
    bad.static_gain = np.ones((2, 8))
    with pytest.raises(ControllerFault, match=r"static_gain must be a finite \(3, 8\) array, got shape \(2, 8\)"):
        ContainedLaw(bad, "x")


class _Slow(Controller):
    name = "slow"
    budget_s = 1e-3

    def design(self, reference, params):
        def slow(time_s):
            time.sleep(2e-3)
            return (0.0, 0.0, 0.0)

        return _Law(slow)


def test_timing_counts_every_call_against_the_budget():
    controller = ContainedController(_Slow(), period_s=1 / 120)
    assert controller.timing() is None and controller.budget_s == 1e-3
    law = controller.design(None, VehicleParams())
    x = np.zeros(8)
    for k in range(5):
        law.command(k / 120, x, x, np.zeros(3))
    timing = controller.timing()
    assert timing["calls"] == 5 and timing["over_budget"] == 5 and timing["budget_us"] == pytest.approx(1000.0)
    # each call sleeps 2 ms, at least (time.sleep's guarantee): the figures are in microseconds; no upper
    # bound, which would measure the machine's load
    assert 2000.0 <= timing["median_us"] <= timing["p99_us"] <= timing["max_us"] < math.inf


def test_the_proxy_is_seen_as_the_controller_it_contains_and_pickles():
    contained = contain(resolve_controller("lpv"), period_s=1 / 120)
    assert isinstance(contained, LpvController) and isinstance(contained, ContainedController)
    assert contained.options == LpvController().options and contained.name == "lpv" and contained.avoids
    copy = pickle.loads(pickle.dumps(contained))
    assert isinstance(copy, ContainedController) and isinstance(copy.inner, LpvController) and copy.period_s == 1 / 120
    assert (
        contain(resolve_controller("none")).avoids is False and contain(resolve_controller("stanley")).budget_s is None
    )
    with pytest.raises(TypeError, match="contain takes a ControllerRef"):  # a name is resolved where it enters
        contain("lpv")


def test_a_controller_that_fails_to_be_created_or_to_design_is_a_design_fault(installed, tmp_path, monkeypatch):
    with pytest.raises(ControllerFault) as caught:
        contain(resolve_controller("broken_controllers:RaiseInDesign")).design(
            straight_reference(20.0, VehicleParams(), 1.0, 1e-3), VehicleParams()
        )
    assert caught.value.phase == "design" and caught.value.message == "ZeroDivisionError: float division by zero"
    assert "broken_controllers.py" in caught.value.traceback

    # a module on the path (resolved in a child process, created here)
    (tmp_path / "swerve_test_unbuildable.py").write_text(
        "from swerve.control.controllers.base import Controller\n\n\n"
        "class Unbuildable(Controller):\n"
        "    name = 'unbuildable'\n\n"
        "    def __init__(self):\n"
        "        raise OSError('no licence server')\n\n"
        "    def design(self, reference, params):\n"
        "        raise AssertionError('never')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        with pytest.raises(ControllerFault, match="failed in design: OSError: no licence server"):
            contain(resolve_controller("swerve_test_unbuildable:Unbuildable"))
    finally:
        sys.modules.pop("swerve_test_unbuildable", None)

    class NotALaw(Controller):
        name = "not-a-law"

        def design(self, reference, params):
            return np.zeros((3, 8))

    with pytest.raises(ControllerFault, match=r"design returned .*, not a swerve.control.laws.Law"):
        ContainedController(NotALaw()).design(None, VehicleParams())


# -- the commands --------------------------------------------------------------------------------


def _squeezed(text: str) -> str:
    return "".join(text.split())  # argparse wraps help lines (and breaks words at hyphens)


def _help(command: str) -> str:
    """`swerve COMMAND --help` as printed, whitespace removed."""
    import contextlib
    import io

    from swerve.cli import build_parser

    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        build_parser().parse_args([command, "--help"])
    return _squeezed(out.getvalue())


def _main(argv, capsys):
    from swerve.cli import main

    status = main(argv)
    captured = capsys.readouterr()
    return status, captured.err


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["run", "--controller", "pure-persuit"],
            r"unknown controller 'pure-persuit' \(available: lpv, .*module:Class path\)",
        ),
        (
            ["run", "--controller", "no_such_module:Thing"],
            r"cannot load controller 'no_such_module:Thing' from no_such_module:Thing: ModuleNotFoundError",
        ),
        (
            ["maneuver", "--controller", "os:path"],
            r"controller 'os:path' \(os:path\) is not a subclass of swerve.control.controllers.base.Controller",
        ),
        (["roa", "--controller", "broken_controllers:Missing"], r"cannot load controller .*AttributeError"),
        (["compare", "--controllers", "lpv,nope"], r"unknown controller 'nope'"),
        (["compare", "--controllers", "lpv,none"], r"controller 'none' never avoids"),
    ],
)
def test_a_controller_that_cannot_be_loaded_is_one_line_and_exit_2(installed, capsys, tmp_path, argv, message):
    status, err = _main([*argv, "--out", str(tmp_path / "out")], capsys)
    assert status == 2 and err.count("\n") == 1 and err.startswith("swerve: error: argument --controller")
    assert __import__("re").search(message, err), err
    assert not (tmp_path / "out").exists()


def test_help_lists_the_built_in_and_installed_controllers(installed):
    # the lists come from the registry: a new built-in controller appears here without a test to edit
    builtins = ", ".join(CONTROLLERS.builtin_names())
    assert CONTROLLERS.plugin_names() == ("pure-pursuit",)
    for command in ("run", "roa", "maneuver", "compare", "test"):
        helped = _help(command)
        assert _squeezed(f"a built-in controller ({builtins})") in helped, command
        assert _squeezed("an installed plug-in (pure-pursuit) or a module:Class path") in helped, command


def test_roa_and_maneuver_stop_on_a_controller_fault_with_one_line_and_exit_1(installed, capsys, tmp_path):
    for command in (["maneuver"], ["roa", "--grid", "2", "--workers", "1"]):
        for name, phase in (("RaiseInDesign", "design"), ("RaiseOnThirdCommand", "command"), ("ReturnNan", "command")):
            status, err = _main(
                [*command, "--controller", f"broken_controllers:{name}", "--out", str(tmp_path / name)], capsys
            )
            line = err.strip().splitlines()[-1]  # the region of attraction's progress bar comes before it
            assert status == 1 and "Traceback" not in err, err
            assert line.startswith(f"swerve: error: controller 'broken_controllers:{name}' failed in {phase}")
            assert line.endswith("; nothing was written") and not (tmp_path / name).exists()


def test_the_example_controller_runs_in_maneuver_and_roa(installed, capsys, tmp_path):
    import json

    status, _ = _main(
        ["maneuver", "--controller", "pure-pursuit", "--control-hz", "125", "--out", str(tmp_path / "m")], capsys
    )
    summary = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert status == 0 and summary["status"] == "ran" and summary["max_lateral_error_m"] < 0.1
    assert summary["controller_identity"]["selected"] == "entry point"
    assert summary["controller_timing"]["calls"] == round(6.0 * 125)  # one call per control tick of the 6 s reference
    status, _ = _main(
        [
            "roa",
            "--controller",
            "pure-pursuit",
            "--grid",
            "2",
            "--range",
            "0.5",
            "--workers",
            "1",
            "--control-hz",
            "125",
            "--out",
            str(tmp_path / "r"),
            "--json",
            str(tmp_path / "r.json"),
        ],
        capsys,
    )
    roa = json.loads((tmp_path / "r.json").read_text())
    assert status == 0 and roa["grid_points"] == 4 and roa["controller"] == "pure-pursuit"


def test_a_campaign_with_a_controller_that_cannot_be_loaded_is_refused_in_one_line(installed):
    from swerve.scenarios.suite.campaign import CampaignError, campaign_from_dict

    with pytest.raises(
        CampaignError, match=r"^controllers: cannot load controller 'broken_controllers:Nope' from .*AttributeError"
    ):
        campaign_from_dict({"scenarios": ["highway-obstacle"], "controllers": ["lpv", "broken_controllers:Nope"]})
    with pytest.raises(
        CampaignError,
        match=(
            r"^controllers: unknown controller 'pure-persuit' "
            r"\(available: lpv.*pure-pursuit, or a module:Class path\)$"
        ),
    ):
        campaign_from_dict({"scenarios": ["highway-obstacle"], "controllers": ["pure-persuit"]})
    campaign = campaign_from_dict(
        {"scenarios": ["highway-obstacle"], "controllers": ["pure-pursuit", "broken_controllers:ReturnNan"]}
    )
    assert [e.controller.name for e in campaign.episodes()] == ["pure-pursuit", "broken_controllers:ReturnNan"]
    assert [e.controller for e in campaign.episodes()] == list(
        campaign.controllers
    )  # the objects the file's names resolved to


def test_subprocesses_find_the_plug_in_through_pythonpath(installed):
    import subprocess

    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([*map(str, (installed, SRC, EXAMPLES)), os.environ.get("PYTHONPATH", "")]),
    }
    code = "from swerve.control.controllers import CONTROLLERS; print(CONTROLLERS.get('pure-pursuit').__module__)"
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True, cwd=installed
    )
    assert out.stdout.strip() == "swerve_pure_pursuit"


def test_a_ref_with_options_creates_its_controller_with_them_and_names_them_in_its_identity():
    import pickle

    shipped = resolve_controller("lqr")
    tuned = shipped.with_options(position_tolerance_m=0.7, rate_tolerance_factor=30.0)
    assert tuned != shipped and tuned.options == (("position_tolerance_m", 0.7), ("rate_tolerance_factor", 30.0))
    assert "options" not in shipped.identity and tuned.identity["options"] == dict(tuned.options)
    assert pickle.loads(pickle.dumps(tuned)) == tuned  # the options travel to the process that creates it
    created = tuned.create()
    assert (created.position_tolerance_m, created.rate_tolerance_factor) == (0.7, 30.0)
    assert tuned.label == "lqr (position_tolerance_m=0.7, rate_tolerance_factor=30)"
    for bad in (float("nan"), [1.0], None):
        with pytest.raises(ValueError, match="is not a finite number or a string"):
            shipped.with_options(position_tolerance_m=bad)
