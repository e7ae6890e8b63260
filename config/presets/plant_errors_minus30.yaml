# Robustness preset: the true plant is 30 % below its nominal values (mass, friction, piezo
# gain) while every controller keeps the nominal design (thesis Sec. 1.4). plant_errors_plus30.yaml: +30 %.
/**:
  ros__parameters:
    plant:
      perturbation:
        mass_scale: 0.7                # reflected mass of the ball screw x 0.7
        friction_scale: 0.7            # LuGre force levels and viscous term x 0.7
        piezo_gain_scale: 0.7          # piezo T_em x 0.7
