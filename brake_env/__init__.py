"""HSBrake: a high-speed train braking on a flexible track (Tran, Ang, Luong & Dai, VSD 2016).

Public API: :func:`simulate_braking`, :func:`simulate_moving_loads`, :class:`Simulator`,
:class:`BrakingResult`, the parameter dataclasses, and :func:`option_names`.
"""

from .options import build_scenario, option_names
from .params import (
    DRY, LOW, VERY_LOW, WET, AdhesionParams, ContactParams, Irregularity, NumericsParams, RailCondition, Scenario,
    TrackParams, TrainParams,
)
from .moving_loads import MovingLoadResult, simulate_moving_loads
from .simulator import (
    BrakingResult, SimulationDivergedError, SimulationError, Simulator, simulate_braking, validate_torques,
)

__version__ = "0.2.0"

__all__ = [
    "AdhesionParams", "BrakingResult", "MovingLoadResult", "simulate_moving_loads", "ContactParams", "DRY", "Irregularity", "LOW", "NumericsParams",
    "RailCondition", "Scenario", "SimulationDivergedError", "SimulationError", "Simulator", "TrackParams",
    "TrainParams", "VERY_LOW", "WET", "build_scenario", "option_names", "simulate_braking", "validate_torques",
]


def _register() -> None:
    from gymnasium.envs.registration import register, registry

    specs = {
        # the paper's case: 70 m/s, dry rail, 1.5 mm sinusoid of 3 m, MEM track
        "HSBrake-v0": {},
        # 50-90 m/s, dry / wet / sudden change of adhesion, random irregularity
        "HSBrakeRandom-v0": {"initial_speed_mps": (50.0, 90.0), "rail": ("dry", "wet", "change"),
                             "irregularity": "random"},
        # rigid track, smooth rail: for quick experiments
        "HSBrakeFast-v0": {"track": "rigid", "irregularity": "smooth"},
    }
    # no registered max_episode_steps: each episode's time limit fits its scenario (HSBrakeEnv,
    # max_episode_s, Episode End); gymnasium.make(..., max_episode_steps=N) still adds a TimeLimit
    for env_id, kwargs in specs.items():
        if env_id not in registry:
            register(id=env_id, entry_point="brake_env.env:HSBrakeEnv", kwargs=kwargs,
                     vector_entry_point="brake_env.vector_env:HSBrakeVectorEnv")
    wsp_specs = {
        # wheel-slide protection with a train's sensors and valves: 70 m/s on the low-adhesion rail
        "HSBrakeWSP-v0": {},
        # 50-90 m/s; dry, low, very low adhesion or a sudden change between them; random irregularity
        "HSBrakeWSPRandom-v0": {"initial_speed_mps": (50.0, 90.0), "rail": ("dry", "low", "very_low", "change"),
                                "change_rails": (("dry", "low"), ("low", "dry"), ("dry", "very_low")),
                                "irregularity": "random"},
    }
    for env_id, kwargs in wsp_specs.items():
        if env_id not in registry:
            register(id=env_id, entry_point="brake_env.wsp_env:HSBrakeWSPEnv", kwargs=kwargs,
                     vector_entry_point="brake_env.wsp_env:HSBrakeWSPVectorEnv")


_register()

from . import batch_simulator, env, vector_env, wsp_env  # noqa: E402,F401  (brake_env.env.HSBrakeEnv etc. after `import brake_env`)
