"""Accuracy evaluation with the HPatches protocol (SuperPoint's), float32 against int8.

See docs/eval.md. Post-processing (the C mirror's specification) is in
keypoints.py, the metrics in metrics.py, data in datasets.py.
"""
