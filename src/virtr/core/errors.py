"""The typed exception hierarchy of virtr.

Every exception the library raises on purpose derives from :class:`VirtrError`; its message
says what is wrong and how to fix it. Only the CLI turns these into exit codes.
"""


class VirtrError(Exception):
    """Root of all errors raised by virtr on purpose."""


class InputError(VirtrError, ValueError):
    """A value given by the caller is invalid (shape, range, finiteness, rigidity)."""


class ConfigError(VirtrError, ValueError):
    """A configuration or preset name is invalid."""


class DataError(VirtrError):
    """A file is missing, unreadable, corrupt or of the wrong kind."""


class SimulationError(VirtrError):
    """The simulation cannot proceed (robot left the world, physics diverged)."""
