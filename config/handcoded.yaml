# [simple] Gains of the hand-coded controller (highway_sim.handcoded), one section per dynamics model.
# [simple] These are also the code defaults (default_gains); a test checks that they agree.
# [simple] Tuned by: python -m highway_sim.tune --rounds 15 --out config/handcoded.yaml
# [simple]   (all built-in tracks, 15/25/35 m/s, one 200 s trial each; mean reward/trial -0.0159, off-road 0/15)
# [complex] Tuned by: python -m highway_sim.tune --dynamics complex --track oval winding_highway straight
# [complex]   figure_eight --speed 15 25 35 45 --trial-time 60 (last of four runs, each from the previous best)
# [complex]   (mean reward/trial -6.53 incl. 5/16 off-road, all where V^2/R is near or above mu g)
gains:
  k_lateral: 0.1657
  k_heading: 1.167
  preview_time: 0.0403
  k_speed: 1.0
gains_complex:
  k_lateral: 0.02391
  k_heading: 0.3446
  preview_time: 0.4045
  k_speed: 1.0
