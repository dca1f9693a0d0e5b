# Vehicle tracking (docs/traffic.md): the lead brakes hard twice (4 m/s^2 from 25 m/s down
# to 10 and to 5 m/s), holds, and accelerates back at 1.5 m/s^2.
name: braking
track: straight
speed: 25.0
max_trial_time: 60.0
lanes: 3
ego_lane: 1
lead:
  gap: 40.0
  profile:
    kind: braking
    speed: 25.0
    events:
      - {time: 10.0, deceleration: 4.0, to_speed: 10.0, hold: 3.0, acceleration: 1.5}
      - {time: 35.0, deceleration: 4.0, to_speed: 5.0, hold: 2.0, acceleration: 1.5}
traffic:
  - {lane: 0, offset: 25.0, speed: 24.0, desired_speed: 26.0}
  - {lane: 2, offset: 0.0, speed: 27.0}
  - {lane: 1, offset: -45.0, speed: 25.0, desired_speed: 30.0}
tracking: {time_gap: 1.5, standstill_distance: 2.0}
