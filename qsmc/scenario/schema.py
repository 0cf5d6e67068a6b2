"""The scenario's limits and names that are not keys: the keys themselves, each default, unit and bound written
once, are qsmc.config's pydantic models (the controllers' and trajectories' from their registries,
`scenario.registered`)."""

from __future__ import annotations

from ..config import METRICS, ScenarioConfig as SCHEMA  # noqa: F401  (scenario.METRICS, scenario.SCHEMA as before)
from ..controllers import registry
from ..vehicle import VehicleParams

_V = VehicleParams()  # the vehicle defaults are written once, in qsmc/vehicle.py

MAX_FILE_BYTES = 1_000_000  # a scenario is a few kB; refuse anything that is not plausibly one
MAX_STEPS = 1_000_000  # physics steps per control step or per logged row (a flight itself has no step cap)
MAX_FLIGHT_STEPS = 2**53  # the step counter is exact in a double up to here
NOISE_BYTES_PER_STEP = 160  # measurement noise is drawn up front: 3 Python floats in a list per control step
MIN_MASS, MIN_INERTIA = 1e-9, 1e-12  # kg, kg m^2: MuJoCo refuses bodies below mjMINVAL = 1e-15
MAX_GAINS_FILE_BYTES = 100_000
PAPER_CONTROLLERS = registry.paper_names()  # what qsmc compare flies by default
