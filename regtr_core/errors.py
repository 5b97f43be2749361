"""Exceptions raised by regtr_core; all are ValueError subclasses so callers can catch one type."""


class RegistrationInputError(ValueError):
    """A point cloud given to the registrar cannot be registered (empty, NaN, wrong shape, too few points)."""


class CheckpointMismatchError(ValueError):
    """A checkpoint does not fit the requested architecture (missing/unexpected keys, shape differences)."""


class PointCloudFileError(ValueError):
    """A point-cloud file is missing, unreadable or in an unsupported format."""
