"""ridejax: the 1978 TARADCOM ride package (TR 12413) in JAX.

Importing ridejax turns on JAX's float64 mode: the reference path and the validation
against the report are float64 throughout (see the README on where float32 is allowed).
"""

from . import _startup

_startup.guard_imports()  # first: importing JAX takes seconds (see ridejax._startup)

import jax as _jax  # noqa: E402

_jax.config.update("jax_enable_x64", True)

from importlib.metadata import PackageNotFoundError as _PNF
from importlib.metadata import version as _version

from . import cards as cards
from . import catalog as catalog
from . import curves as curves
from . import dynamics as dynamics
from . import integrate as integrate
from . import metrics as metrics
from . import terrain as terrain
from . import units as units
from . import design as design
from . import objectives as objectives
from . import tune as tune
from .cards import read_terrain as read_terrain
from .cards import read_vehicle as read_vehicle
from .cards import write_terrain as write_terrain
from .cards import write_vehicle as write_vehicle
from .catalog import load_terrain as load_terrain
from .catalog import load_vehicle as load_vehicle
from .curves import PiecewiseLinear as PiecewiseLinear
from .dynamics import DEFAULT_SMOOTHING as DEFAULT_SMOOTHING
from .dynamics import EXACT as EXACT
from .dynamics import Smoothing as Smoothing
from .errors import InputError as InputError
from .errors import ModelWarning as ModelWarning
from .integrate import Road as Road
from .integrate import Trajectory as Trajectory
from .integrate import make_road as make_road
from .integrate import simulate as simulate
from .run import RideResult as RideResult
from .run import load_record as load_record
from .run import ride as ride
from .run import save_record as save_record
from .terrain import Terrain as Terrain
from .terrain import bridge as bridge
from .vehicle import Damper as Damper
from .vehicle import Hitch as Hitch
from .vehicle import Sprocket as Sprocket
from .vehicle import Tandem as Tandem
from .vehicle import Vehicle as Vehicle
from .vehicle import Wheel as Wheel
from . import roughness as roughness
from . import plotting as plotting
from . import tables as tables
from . import speed_limit as speed_limit
from . import sweep as sweep
from .roughness import random_profile as random_profile
from .speed_limit import bwheels as bwheels
from .speed_limit import obstacle_surface as obstacle_surface
from .speed_limit import speed_limit_surface as speed_limit_surface
from . import limit_uncertainty as limit_uncertainty
from .limit_uncertainty import RoughnessLimits as RoughnessLimits
from .limit_uncertainty import limit_speed_by_roughness as limit_speed_by_roughness
from . import speed_tune as speed_tune
from .speed_tune import SpeedTuneResult as SpeedTuneResult
from .speed_tune import tune_for_speed as tune_for_speed
from . import pareto as pareto
from .pareto import ParetoFront as ParetoFront
from .pareto import non_dominated as non_dominated
from .pareto import pareto_front as pareto_front
from . import streaming as streaming
from .streaming import simulate_metrics as simulate_metrics
from .xla_options import use_compilation_cache as use_compilation_cache
from .xla_options import use_cpu_devices as use_cpu_devices
from .xla_options import use_fast_cpu_loops as use_fast_cpu_loops

try:
    __version__ = _version("ridejax")
except _PNF:  # running from a source tree without an install
    __version__ = "0+unknown"
