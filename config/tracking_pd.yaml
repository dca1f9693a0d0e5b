# Tracking PD gains, tuned by: python -m highway_sim.traffic.baseline --scenario steady sinusoidal braking --seeds 3 --out config/tracking_pd.yaml
# mean reward/trial -12.6828, failures 0/9
gains:
  k_gap: 0.2833546511627907
  k_relative_speed: 1.352
