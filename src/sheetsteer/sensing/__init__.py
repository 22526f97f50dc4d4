"""What the controller can measure: the edge sensors, the wheel and steering encoders,
and the sampled loop's measurement model (noise, quantization, delay, faults).

It reads the plant (:mod:`sheetsteer.model`) and knows nothing of estimators or control.
"""
