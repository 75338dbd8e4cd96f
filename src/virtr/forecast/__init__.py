"""Localizability forecast: where a taught route's repeat will localize well, before driving.

- :func:`run_forecast` (``virtr forecast``): simulated scans from the reconstruction at the
  teach vertices, registered to the submaps as the repeat does, classified per stretch;
- :func:`write_forecast`, :func:`load_forecast`: ``SITE/routes/NAME/forecast/`` (JSON,
  GeoJSON in WGS84, a plot over the orthophoto);
- :func:`score_stretches`: hit and false-alarm rates against a repeat's weak stretches.

It sits beside repeat and evaluate: it uses the sensor model and the localizer, never the truth.
"""

from virtr.forecast.localizability import (
    GOOD,
    REASONS,
    WEAK,
    ForecastConfig,
    SampleForecast,
    Stretch,
    classify_stretches,
    predict_samples,
)
from virtr.forecast.outputs import (
    forecast_dir,
    forecast_from_dict,
    forecast_geojson,
    forecast_status,
    forecast_to_dict,
    load_forecast,
    plot_forecast,
    write_forecast,
)
from virtr.forecast.score import ForecastScore, run_weak_stretches, score_stretches
from virtr.forecast.site import Forecast, run_forecast

__all__ = [
    "GOOD",
    "REASONS",
    "WEAK",
    "Forecast",
    "ForecastConfig",
    "ForecastScore",
    "SampleForecast",
    "Stretch",
    "classify_stretches",
    "forecast_dir",
    "forecast_from_dict",
    "forecast_geojson",
    "forecast_status",
    "forecast_to_dict",
    "load_forecast",
    "plot_forecast",
    "predict_samples",
    "run_forecast",
    "run_weak_stretches",
    "score_stretches",
    "write_forecast",
]
