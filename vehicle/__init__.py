"""The nonlinear bicycle model of the paper, section II: parameters, tires, loads, dynamics, integration.

The names below are loaded on first use (PEP 562), so that `from swerve.vehicle import VehicleParams`
(a spec, the CLI's help) imports no numba: the compiled kernels come in with the first model function.
"""

if __name__ != "swerve.vehicle":  # the repository root is on sys.path: see swerve/common/toplevel.py
    from swerve.common.toplevel import yield_to_installed

    yield_to_installed(__name__, __file__)
else:
    import importlib

    #: Public name -> the module of this package that defines it.
    _HOMES = {
        **dict.fromkeys(
            (
                "INPUT_NAMES",
                "N_INPUTS",
                "N_SATURATIONS",
                "N_STATES",
                "SATURATION_NAMES",
                "STATE_NAMES",
                "derivatives",
                "free_rolling_state",
                "lft_terms",
                "saturation_inputs",
                "saturations",
            ),
            "dynamics",
        ),
        **dict.fromkeys(("SimulationResult", "rk4_step", "simulate", "simulate_closed_loop"), "integrate"),
        "VehicleParams": "params",
        "tire_forces": "tire",
    }
    __all__ = sorted(_HOMES)

    def __getattr__(name: str):
        if name not in _HOMES:
            raise AttributeError(f"module 'swerve.vehicle' has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
        globals()[name] = value  # found once, then an ordinary attribute
        return value

    def __dir__():
        return sorted({*globals(), *__all__})
