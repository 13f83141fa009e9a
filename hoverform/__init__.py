"""hoverform: spatial-domain MPC of hovercraft formations (Siddaramappa 2015, corrected).

``hoverform.run(RunConfig) -> RunResult`` runs one closed loop; the modules hold
one concept each (vehicle, dubins, path, formation, reference, spatial,
collocation, ocp, solvers, updater, plant, scenarios, metrics, run).
"""

from .config import RunConfig, from_dict, to_dict
from .errors import ArgumentError, ConfigError, HoverformError, PathDomainError

from .run import nlp_sizes, run, validate  # noqa: E402  (binds the function over the submodule name)

__all__ = ["run", "validate", "nlp_sizes", "RunConfig", "from_dict", "to_dict", "ConfigError", "HoverformError",
           "ArgumentError", "PathDomainError"]
__version__ = "0.1.0"
