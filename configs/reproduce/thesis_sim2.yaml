# Thesis §6.3, Simulation II: FLC vs LQR (thesis Figs. 6.6–6.8). The thesis's LQR is
# Q = 2·I8, R = I2 ("care" on the chapter 4 model); it then prints a gain it says was
# hand-optimised, which cannot be derived from the model as printed (docs/CONTROLLERS.md).
# Both are run, and so is a sensibly weighted LQR (physical weights) on the same roads.
# Steps: 5 cm at 0.5 s (second at 2.5 s), suspjax's choice (the thesis's figures are lost).
#   python -m suspjax.reproduce
model:
  type: front_axle          # 4 DOF roll plane, thesis §6 parameters (SPEC §3.2)
  linear: false             # "a nonlinear four degree of freedom system"

simulation:
  dt: 0.001                 # s, RK4, control held over each step
  duration: 6.0             # s: both steps and the passive settling after the second
  dtype: float64
  travel_limit: 0.1

scenarios:                  # thesis §6.2–6.5: the three road cases of every simulation
  - name: same_bumps        # "Same bumps on both wheels": two consecutive steps, both wheels
    road: {type: double_step, height: 0.05, start: 0.5, second_start: 2.5, rise_time: 0.0}
  - name: right_only        # "no bump on Left wheel and a step variation ... on the Right wheel"
    road: {type: step, height: 0.05, start: 0.5, rise_time: 0.0, side: right}
  - name: left_only         # "... & vice versa"
    road: {type: step, height: 0.05, start: 0.5, rise_time: 0.0, side: left}

controllers:
  - {name: flc, type: fuzzy, preset: thesis}
  - {name: lqr_thesis, type: lqr, weights: thesis}          # Q = 2·I, R = I: almost passive
  - {name: lqr_printed, type: lqr, weights: printed_gain}   # the printed K row, both actuators
  - {name: lqr_physical, type: lqr, weights: physical, body_acc: 1.0, susp_travel: 0.03, tire_deflection: 0.006, force: 1000.0}
  - {name: passive, type: passive}                          # reference
