"""Object detectors: a common interface, a registry by architecture name, ONNX decoders."""
