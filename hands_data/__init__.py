"""hands-data: typed, fast data tooling for the 3HANDS handover dataset."""

from hands_data.errors import *  # noqa: F403
from hands_data.errors import __all__ as _errors_all
from hands_data.motion import EndSite, Motion

__version__ = "0.1.0"

__all__ = [*_errors_all, "EndSite", "Motion", "__version__"]
