# Speed and turn rate change, with a stop (core.reference.MANEUVERS): outside Assumption 1, as a
# user's trajectory is. The README's study runs it with every law, ideal and through a sensor.
name: maneuvers
description: Straight runs, turns both ways, speed changes and a stop (time-varying v_r and omega_r)
duration_s: 60.0
rate_hz: 100.0
reference: {kind: maneuvers, v_r: 0.5, omega_r: 0.6}
initial_error: [0.2, 0.2, 0.2]
controller:
  law: composite
