"""An exported controller: the regressor window, the sidecar, the ONNX graph and its evaluators,
and the one control step shared by the node and the simulators.
"""
