"""Exceptions raised by msg_tools; all are ValueError subclasses so callers can catch one type."""


class PointCloudFormatError(ValueError):
    """A PointCloud2 message is inconsistent (sizes, fields, datatypes) or cannot hold the given points."""


class BagError(ValueError):
    """A bag is missing, unreadable, corrupt, or lacks a requested topic; the message names file and topic."""


class SyncError(ValueError):
    """An approximate-time synchronizer was configured or fed wrongly (bad index, slop, queue size, stamp)."""


class GroundTruthError(ValueError):
    """Ground truth cannot be obtained: unknown frames, no path between them, stamp outside the data, bad file."""


class DataFileError(ValueError):
    """A shared data file (../shared/data npz) is missing, corrupt, or lacks an array; the message names it."""
