"""User code cannot end the process through the controller seam: sys.exit, GeneratorExit and any other
BaseException become a ControllerFault (in import, creation, design and command); only KeyboardInterrupt passes."""

from __future__ import annotations

import textwrap

import pytest

from swerve.control.controllers import resolve_controller
from swerve.control.controllers.contained import ControllerFault, contain
from swerve.control.reference import reference_maneuver

MODULE = textwrap.dedent(
    """
    import sys
    from swerve.control.controllers.lqr import LqrController
    from swerve.control.laws import Law

    class Odd(BaseException):
        pass

    RAISED = {"exit": lambda: sys.exit(0), "exit7": lambda: sys.exit(7), "generator": GeneratorExit,
              "odd": Odd, "interrupt": KeyboardInterrupt}

    def _raise(kind):
        error = RAISED[kind]
        if callable(error) and not isinstance(error, type):
            error()
        raise error()

    class _Law(Law):
        def __init__(self, kind):
            self.kind = kind

        def command(self, time_s, state, reference_state, reference_input):
            _raise(self.kind)

    def _controller(kind, phase):
        class Hostile(LqrController):
            name = f"hostile-{kind}-{phase}"

            def __init__(self):
                if phase == "create":
                    _raise(kind)

            def design(self, reference, params):
                if phase == "design":
                    _raise(kind)
                return _Law(kind)

        return Hostile

    for kind in RAISED:
        for phase in ("create", "design", "command"):
            globals()[f"{kind.capitalize()}In{phase.capitalize()}"] = _controller(kind, phase)
    """
)


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    (folder / "hostile_exits.py").write_text(MODULE)
    (folder / "exits_on_import.py").write_text("import sys\nsys.exit(0)\n")
    import sys

    sys.path.insert(0, str(folder))
    yield
    sys.path.remove(str(folder))


@pytest.fixture(scope="module")
def reference(params):
    return reference_maneuver(params=params)


def _through_the_seam(name, reference, params):
    controller = contain(resolve_controller(f"hostile_exits:{name}"))
    law = controller.design(reference, params)
    state = reference.states[0]
    return law.command(0.0, state, state, reference.inputs[0])


@pytest.mark.parametrize(
    "kind, shown",
    [("Exit", "SystemExit: 0"), ("Exit7", "SystemExit: 7"), ("Generator", "GeneratorExit"), ("Odd", "Odd")],
)
@pytest.mark.parametrize("phase", ["Create", "Design", "Command"])
def test_an_exit_or_another_base_exception_is_a_fault_of_the_controller(kind, shown, phase, hostile, reference, params):
    with pytest.raises(ControllerFault) as fault:
        _through_the_seam(f"{kind}In{phase}", reference, params)
    assert fault.value.message.startswith(shown) and fault.value.phase == (
        "command" if phase == "Command" else "design"
    )


@pytest.mark.parametrize("phase", ["Create", "Design", "Command"])
def test_an_interrupt_still_interrupts(phase, hostile, reference, params):
    with pytest.raises(KeyboardInterrupt):
        _through_the_seam(f"InterruptIn{phase}", reference, params)


def test_a_module_that_exits_on_import_is_refused_in_one_line(hostile):
    with pytest.raises(ValueError) as refusal:
        resolve_controller("exits_on_import:Anything")
    assert "SystemExit: 0" in str(refusal.value) and len(str(refusal.value).splitlines()) == 1
