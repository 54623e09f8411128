"""Inference APIs of srcf-uav (not config-built modules)."""
from .uav_stream_inferencer import StreamInputError, UAVStreamInferencer

__all__ = ['StreamInputError', 'UAVStreamInferencer']
