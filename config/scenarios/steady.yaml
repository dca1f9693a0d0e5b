# Vehicle tracking (docs/traffic.md): a lead at a steady 25 m/s, IDM traffic in both
# neighbouring lanes and one IDM follower behind the controlled vehicle.
name: steady
track: straight
speed: 25.0                 # [m/s] the controlled vehicle's initial speed
max_trial_time: 60.0        # [s]
lanes: 3
ego_lane: 1
vehicle: {length: 5.0, width: 1.8}
lead:
  gap: 30.0                 # [m] starts 9.5 m closer than the desired 2 + 1.5 * 25 = 39.5 m
  profile: {kind: steady, speed: 25.0}
traffic:
  - {lane: 0, offset: 20.0, speed: 24.0, desired_speed: 26.0}
  - {lane: 0, offset: -40.0, speed: 24.0, desired_speed: 28.0}
  - {lane: 2, offset: 10.0, speed: 30.0}
  - {lane: 1, offset: -50.0, speed: 25.0, desired_speed: 30.0}
tracking: {time_gap: 1.5, standstill_distance: 2.0}
