"""The ground floor: the package's errors, numba's njit with its cache, output-path checks and the
version. Imports nothing else of scara_qp."""

from .errors import BackendError, ConfigError, ScaraQPError
from .version import __version__

__all__ = ["BackendError", "ConfigError", "ScaraQPError", "__version__"]
