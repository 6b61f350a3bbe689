"""Studies: TOML study files and running them (assess, maps, forecasts, mobile bases)."""
from kinrel._core.lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "kinrel.study.files": ["Study", "Target", "load_study", "parse_study"],
    "kinrel.study.maps": ["MAP_KEYS", "map_keep_out", "map_settings", "study_map", "study_section"],
    "kinrel.study.mobile": ["Localisation", "compare_fixed_base", "parse_localisation"],
    "kinrel.study.forecast": [
        "DegradationSpec", "TargetForecast", "StudyForecast", "degradation_spec", "forecast_study",
        "target_reliability", "covariance_reliability",
    ],
})
