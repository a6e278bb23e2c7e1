"""The one family of errors rigor raises on purpose.

Every message says what is wrong and what to do; the CLI prints ``str(error)`` as one line and exits 2.
"""


class RigorError(Exception):
    """Base class: an expected failure with a message written for the user."""


class CaptureError(RigorError):
    """The input capture is unusable (aspect ratio, unreadable image, timestamps, too few panoramas)."""


class ConfigError(RigorError):
    """A configuration file or option is invalid."""


class BackendError(RigorError):
    """A backend (predictor, descriptor, masker) is unavailable or returned unusable output."""


class WeightsMissingError(BackendError):
    """A backend's checkpoint is missing or does not verify."""


class WeightsFetchError(BackendError):
    """A checkpoint download failed or what arrived does not verify (truncated, wrong sha256)."""


class PredictionError(BackendError):
    """A prediction is unusable: NaN/inf depth, empty confidence, wrong shapes."""


class ArtifactError(RigorError):
    """An artifact in the store is missing, corrupted or half-written."""


class OutputDirError(RigorError):
    """The output directory belongs to another capture or cannot be written."""
