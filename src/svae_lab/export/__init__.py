"""A trained run to a detector bundle (`python -m svae_lab.export`): the preprocessing as ONNX
operators, the bundle's writer, its parity with the platform's own test predictions and its
registration as an MLflow Model. Needs torch and onnx; the robot runtime (`svae_lab.deploy`)
never imports it."""
