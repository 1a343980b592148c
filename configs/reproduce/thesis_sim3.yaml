# Thesis §6.4, Simulation III: two FLCs vs one FLC with only left-wheel inputs
# (thesis Figs. 6.10–6.12). "One FLC with left inputs" is read two ways: the left FLC drives
# both actuators (fault single_left, the thesis's Fig. 6.9 Simulink model), or the right
# controller is dead and its actuator gives no force (fault dead_right, "one of the
# controller stops performing"). Steps: 5 cm at 0.5 s (second at 2.5 s), suspjax's choice.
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
  - {name: flc, type: fuzzy, preset: thesis}                              # two FLCs
  - {name: flc_single_left, type: fuzzy, preset: thesis, fault: single_left}
  - {name: flc_dead_right, type: fuzzy, preset: thesis, fault: dead_right}
  - {name: passive, type: passive}                                        # reference
