# Example custom track (load with highway_sim.track.load_track_yaml or SimConfig.track set to this
# path). A rounded rectangle: 4 x (straight, clothoid in, arc, clothoid out) of 90 deg each.
# Each clothoid turns by length * curvature / 2 = 40 m * 0.01 / 2 = 0.2 rad = 11.459156 deg,
# so each arc turns 90 - 2 * 11.459156 = 67.081688 deg.
name: example_loop
closed: true              # a closed track must end where it starts (within 1 m and 0.57 deg)
lane_width: 3.7           # [m]
start: {x: 0.0, y: 0.0, heading_deg: 0.0}
segments:
  - {type: straight, length: 600.0}
  - {type: clothoid, length: 40.0, curvature_end: 0.01}   # curvature from 0 to 1/100 m
  - {type: arc, radius: 100.0, angle_deg: 67.081688}      # left turn (positive)
  - {type: clothoid, length: 40.0, curvature_end: 0.0}
  - {type: straight, length: 300.0}
  - {type: clothoid, length: 40.0, curvature_end: 0.01}
  - {type: arc, radius: 100.0, angle_deg: 67.081688}
  - {type: clothoid, length: 40.0, curvature_end: 0.0}
  - {type: straight, length: 600.0}
  - {type: clothoid, length: 40.0, curvature_end: 0.01}
  - {type: arc, radius: 100.0, angle_deg: 67.081688}
  - {type: clothoid, length: 40.0, curvature_end: 0.0}
  - {type: straight, length: 300.0}
  - {type: clothoid, length: 40.0, curvature_end: 0.01}
  - {type: arc, radius: 100.0, angle_deg: 67.081688}
  - {type: clothoid, length: 40.0, curvature_end: 0.0}
