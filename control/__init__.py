"""Reference maneuvers, linearization, LPV polytope, LMI synthesis, controllers and their analysis."""

if __name__ != "swerve.control":  # the repository root is on sys.path: see swerve/common/toplevel.py
    from swerve.common.toplevel import yield_to_installed

    yield_to_installed(__name__, __file__)
