"""Text from a user's code is made safe to print and write: a lone surrogate is escaped, never raised."""

import json

from swerve.common.text import described, escaped_surrogates
from swerve.control.controllers.contained import ControllerFault


def test_a_lone_surrogate_is_escaped_and_the_rest_kept():
    assert escaped_surrogates("ok \ud800 é \udcff") == "ok \\ud800 é \\udcff"
    assert escaped_surrogates("plain") == "plain"
    escaped_surrogates("\ud800").encode("utf-8")  # an output can carry it


class Unprintable(Exception):
    def __str__(self):
        raise RuntimeError("no")


def test_an_exception_whose_message_cannot_be_made_still_gets_one():
    assert described(ValueError("bad \ud800")) == "bad \\ud800"
    assert "cannot be shown" in described(Unprintable())


def _raised(error):
    """`error` as caught one frame above the user's code that raised it (as the controller containment does)."""

    def users_code():
        raise error

    try:
        users_code()
    except BaseException as caught:  # noqa: BLE001 - what a user's controller raises
        return caught


def test_a_controller_fault_carries_a_users_surrogates_into_every_output():
    fault = ControllerFault.from_exception("mine:Ctl", "command", _raised(ValueError("bad \ud800 char")), 2.5)
    for text in (fault.line(), fault.message, fault.traceback):
        text.encode("utf-8")
        assert "\\ud800" in text
    json.dumps(fault.to_dict(2.5), ensure_ascii=False).encode("utf-8")
    other = ControllerFault.from_exception("mine:Ctl", "design", _raised(Unprintable()))
    assert "cannot be shown" in other.message and other.traceback
