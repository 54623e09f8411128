from .uav_detection_eval import (UAVMetricData, accumulate, centre_distances,  # noqa: F401
                                 evaluate_class, nds)
from .uav_metric import UAVMetric, format_breakdown, format_table_i  # noqa: F401

__all__ = ['UAVMetric', 'UAVMetricData', 'accumulate', 'evaluate_class', 'centre_distances',
           'nds', 'format_table_i', 'format_breakdown']
