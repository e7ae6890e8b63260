# Robustness preset: the true plant is 30 % above its nominal values (mass, friction, piezo
# gain) while every controller keeps the nominal design (thesis Sec. 1.4). Use 0.7 for -30 %.
/**:
  ros__parameters:
    plant:
      perturbation:
        mass_scale: 1.3                # reflected mass of the ball screw x 1.3
        friction_scale: 1.3            # LuGre force levels and viscous term x 1.3
        piezo_gain_scale: 1.3          # piezo T_em x 1.3
