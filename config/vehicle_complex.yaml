# Complex vehicle model (highway_sim.dynamics.ComplexDynamics): a mid-size sedan standing in for
# the paper's PATH model (Lincoln Town Car longitudinal / Toyota Celica lateral dynamics).
# Dynamic bicycle model after Rajamani, "Vehicle Dynamics and Control", 2nd ed., Springer 2012
# (Sec. 2.3, eqs. for the single-track model), with Pacejka magic-formula lateral tyre forces
# (Pacejka, "Tire and Vehicle Dynamics", 3rd ed., 2012). Loaded by config.load_vehicle_params;
# the code defaults (ComplexParams) are the same values (a test checks they agree).
vehicle:
  # --- chassis: the passenger-sedan example parameters used in Rajamani (2012), lateral
  #     control chapters (m = 1573 kg, Iz = 2873 kg m^2, lf = 1.1 m, lr = 1.58 m, 80 kN/rad
  #     per tyre). Wheelbase lf + lr = 2.68 m (the simple model's W is 2.8 m).
  mass: 1573.0                        # [kg]
  yaw_inertia: 2873.0                 # [kg m^2]
  lf: 1.10                            # [m] CG to front axle
  lr: 1.58                            # [m] CG to rear axle
  cornering_stiffness_front: 160000.0 # [N/rad] per axle = 2 x 80000 N/rad per tyre (Rajamani)
  cornering_stiffness_rear: 160000.0  # [N/rad] per axle = 2 x 80000 N/rad per tyre (Rajamani)
  # --- tyres: Fy = D sin(C atan(B a - E (B a - atan(B a)))), D = mu Fz, B = C_alpha / (C D)
  mu: 1.0                             # [-] peak friction, dry asphalt (Pacejka 2012; Rajamani Ch. 13: ~1)
  pacejka_c: 1.9                      # [-] shape factor of the common "dry tarmac" coefficient set
  pacejka_e: 0.97                     #     (B = 10, C = 1.9, D = 1, E = 0.97; typical Pacejka values as
                                      #     tabulated e.g. in MathWorks' Magic Formula tire block docs).
                                      #     B is derived from the cornering stiffness (~9.3 here).
  # --- actuators (engineering estimates, not from a textbook)
  steering_time_constant: 0.1         # [s] steering servo lag (EPS bandwidth ~1.5 Hz)
  steering_rate_limit: 0.35           # [rad/s] road wheel (~320 deg/s at the hand wheel, 16:1 ratio)
  drive_time_constant: 0.3            # [s] powertrain lag; Rajamani (2012) Ch. 5 models the lower-level
  brake_time_constant: 0.15           # [s] longitudinal loop as a first-order lag of a few tenths of a s
  max_drive_power: 150000.0           # [W] mid-size sedan engine (estimate)
  brake_bias_front: 0.6               # [-] share of braking force on the front axle (typical)
  # --- resistances
  drag_coefficient: 0.30              # [-] Cd of a current mid-size sedan (0.28-0.32)
  frontal_area: 2.2                   # [m^2] mid-size sedan
  air_density: 1.225                  # [kg/m^3] ISA sea level
  rolling_resistance: 0.015           # [-] passenger tyres on asphalt, 0.01-0.015 (Rajamani Ch. 4; Gillespie 1992)
  # --- numerics
  blend_speed_low: 3.0                # [m/s] kinematic bicycle model below (no 1/vx singularity);
  blend_speed_high: 5.0               # [m/s] dynamic above, linear blend between (Kabzan et al., RA-L 2019)
  substep: 0.01                       # [s] RK4 step inside each control step
