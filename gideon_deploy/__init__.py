"""gideon-deploy: ONNX keypoint networks to bit-exact int8 C for the STM32N6."""

__version__ = "0.1.0"
