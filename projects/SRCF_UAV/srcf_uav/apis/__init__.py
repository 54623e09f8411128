"""Inference APIs of srcf-uav (not config-built modules)."""
from .onnx_export import SRCFUAVExportModule, decode_outputs, export_inputs, export_onnx
from .uav_stream_inferencer import StreamInputError, UAVStreamInferencer

__all__ = ['StreamInputError', 'UAVStreamInferencer', 'SRCFUAVExportModule', 'export_inputs',
           'export_onnx', 'decode_outputs']
