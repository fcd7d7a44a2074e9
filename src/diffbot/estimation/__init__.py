"""State estimation: dead reckoning, diffbot's EKF and the paper's EKF, behind one pipeline.

The per-reading logic is written once, compiled (``step``), and run by the ROS nodes, the offline
replay and the closed-loop simulation through ``Pipeline``.
"""
from diffbot.estimation.config import EstimationConfig, load_estimation_config, load_geometry
from diffbot.estimation.pipeline import SENSORS_USED, Pipeline, make_pipeline
from diffbot.estimation.records import ESTIMATORS

__all__ = ['ESTIMATORS', 'SENSORS_USED', 'EstimationConfig', 'Pipeline', 'load_estimation_config', 'load_geometry',
           'make_pipeline']
