"""G&CNet runtime: ONNX policy, target logic, and the thin controller node."""
