"""
Sensing and estimation
======================

With ``sensing = "edges"`` the controller no longer reads the state: two side-edge
line sensors and a lead-edge sensor see the sheet's edges, encoders count the wheels,
and an extended Kalman filter estimates the pose. Here every sheet sensor is blacked
out for 50 ms in the middle of q1: the estimate is dead-reckoned, its 2σ band opens,
and it closes at the first reading.
"""

from sheetsteer import paper_scenario, simulate
from sheetsteer.plots import plot_estimation, plot_sensor_layout

sc = paper_scenario(control_rate_hz=2000.0, sensor_noise=True, sensing="edges",
                    sheet_sensor_blackout_at_s=0.3, sheet_sensor_blackout_for_s=0.05,
                    t_end_s=1.0)

# %%
# Where the sensors sit under the sheet.
plot_sensor_layout(sc)

# %%
# The estimation error of x, y and φ with its ±2σ band, and when each sensor read.
res = simulate(sc)
s = res.summary()
print(f"y estimation error: {1e3 * s['estimation_rms_y_mm']:.2f} µm RMS, "
      f"blind for {s['blind_s']:.3f} s")
plot_estimation(res)
