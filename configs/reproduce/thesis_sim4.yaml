# Thesis §6.5, Simulation IV: two FLCs vs one FLC with only right-wheel inputs
# (thesis Figs. 6.14–6.16): the right FLC drives both actuators (single_right), or the left
# controller is dead (dead_left). Steps: 5 cm at 0.5 s (second at 2.5 s), suspjax's choice.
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
  - {name: flc_single_right, type: fuzzy, preset: thesis, fault: single_right}
  - {name: flc_dead_left, type: fuzzy, preset: thesis, fault: dead_left}
  - {name: passive, type: passive}                                        # reference
