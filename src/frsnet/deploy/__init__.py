"""Deployment: ONNX export (:mod:`.onnx_export`) and the runtimes that run it (:mod:`.runtimes`)."""
