"""UAV survey of the twin: flight plans, photo rendering from the ground-truth mesh, EXIF GPS.

Example:
    >>> from virtr.survey import SurveyConfig
    >>> SurveyConfig(density=0.5).photo_spacing_m
    1.0
"""

from virtr.survey.config import RenderConfig, SurveyConfig
from virtr.survey.plan import PASS_TYPES, SurveyPlan, plan_survey
from virtr.survey.render import SurveyRenderer
from virtr.survey.run import SurveyResult, read_cameras, run_survey

__all__ = [
    "PASS_TYPES",
    "RenderConfig",
    "SurveyConfig",
    "SurveyPlan",
    "SurveyRenderer",
    "SurveyResult",
    "plan_survey",
    "read_cameras",
    "run_survey",
]
