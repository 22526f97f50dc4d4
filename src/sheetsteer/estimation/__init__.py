"""From raw readings to the controller's state: the extended Kalman filter, the extended
Luenberger observer, the pose acquisition and the edge-sensor fault monitor.

It reads the plant (:mod:`sheetsteer.model`) and the sensors (:mod:`sheetsteer.sensing`).
"""
