"""The nonlinear bicycle model of the paper, section II: parameters, tires, loads, dynamics, integration."""

if __name__ != "swerve.vehicle":  # the repository root is on sys.path: see swerve/_toplevel.py
    from swerve._toplevel import yield_to_installed

    yield_to_installed(__name__, __file__)
else:
    from ._jit_cache import configure_numba_cache

    configure_numba_cache()  # before any kernel is compiled: see vehicle/_jit_cache.py

    from .dynamics import (
        INPUT_NAMES,
        N_INPUTS,
        N_SATURATIONS,
        N_STATES,
        SATURATION_NAMES,
        STATE_NAMES,
        derivatives,
        free_rolling_state,
        lft_terms,
        saturation_inputs,
        saturations,
    )
    from .integrate import SimulationResult, rk4_step, simulate, simulate_closed_loop
    from .params import VehicleParams
    from .tire import tire_forces

    __all__ = [
        "INPUT_NAMES",
        "N_INPUTS",
        "N_SATURATIONS",
        "N_STATES",
        "SATURATION_NAMES",
        "STATE_NAMES",
        "SimulationResult",
        "VehicleParams",
        "derivatives",
        "free_rolling_state",
        "lft_terms",
        "rk4_step",
        "saturation_inputs",
        "saturations",
        "simulate",
        "simulate_closed_loop",
        "tire_forces",
    ]
