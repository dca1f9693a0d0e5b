# Vehicle tracking on a closed track (docs/traffic.md): the oval with two lanes, a steady lead
# at 22 m/s and IDM traffic in the inner lane; lanes on a curve have their own arc length.
name: oval_traffic
track: oval
speed: 22.0
max_trial_time: 60.0
lanes: 2
ego_lane: 0
lead:
  gap: 35.0
  profile: {kind: sinusoidal, speed: 22.0, amplitude: 2.0, period: 30.0}
traffic:
  - {lane: 1, offset: 0.0, speed: 24.0}
  - {lane: 1, offset: 60.0, speed: 24.0}
  - {lane: 0, offset: -60.0, speed: 22.0, desired_speed: 28.0}
