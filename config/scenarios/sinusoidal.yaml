# Vehicle tracking (docs/traffic.md): the lead oscillates 25 +/- 4 m/s with a 20 s period.
name: sinusoidal
track: straight
speed: 25.0
max_trial_time: 60.0
lanes: 3
ego_lane: 1
lead:
  gap: 40.0
  profile: {kind: sinusoidal, speed: 25.0, amplitude: 4.0, period: 20.0}
traffic:
  - {lane: 0, offset: 15.0, speed: 24.0, desired_speed: 26.0}
  - {lane: 2, offset: -20.0, speed: 28.0}
  - {lane: 1, offset: -50.0, speed: 25.0, desired_speed: 30.0}
tracking: {time_gap: 1.5, standstill_distance: 2.0}
