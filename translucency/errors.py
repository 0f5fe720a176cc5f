"""The one error type of the toolkit, with a subclass per area.

Every message is one line that names the culprit (file, row, column, value) and says how to fix it;
the command line prints it as ``translucency: <message>`` without a traceback.
"""

__all__ = [
    "TranslucencyError",
    "StimulusError",
    "RenderError",
    "MetricError",
    "StudyError",
    "AnalysisError",
    "ManifoldError",
    "EditorError",
    "InputFileError",
]


class TranslucencyError(Exception):
    """Base class of every error the toolkit raises on purpose."""


class InputFileError(TranslucencyError):
    """A file given by the user is missing, unreadable or malformed."""


class StimulusError(TranslucencyError):
    """Bad material, geometry, lighting or stimulus-set input."""


class RenderError(TranslucencyError):
    """Mitsuba could not be set up or a render failed."""


class MetricError(TranslucencyError):
    """Unknown metric, mismatched images, missing weights."""


class StudyError(TranslucencyError):
    """Bad 2AFC or editing-study design, export, import or answers."""


class AnalysisError(TranslucencyError):
    """Bad input to a statistical analysis."""


class ManifoldError(TranslucencyError):
    """Manifold building, interpolation, inversion or checks failed."""


class EditorError(TranslucencyError):
    """Bad editor configuration or request."""
