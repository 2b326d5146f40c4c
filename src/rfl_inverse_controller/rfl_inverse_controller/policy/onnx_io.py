"""The contract of a controller's ONNX file: its input and output names and the versions it is
written with. Kept apart from the exporter, so that reading a policy does not import ``onnx``.
"""

from __future__ import annotations

__all__ = ["INPUT_NAME", "IR_VERSION", "OPSET", "OUTPUT_NAME"]

#: The graph's input: the raw regressor, batch × L (the sidecar's units).
INPUT_NAME = "regressor"
#: The graph's output: the command, batch × 1, V.
OUTPUT_NAME = "voltage"
#: The ONNX operator set the exporter writes.
OPSET = 17
#: ONNX IR version written into the model file.
IR_VERSION = 8
