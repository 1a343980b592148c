# Thesis §6.2, Simulation I: active suspension (two FLCs, one per wheel) vs passive
# (thesis Figs. 6.2–6.4). The thesis gives no step heights or times (its figures are lost):
# 5 cm ideal steps at 0.5 s (the second of the double step at 2.5 s) are suspjax's choice.
#   python -m suspjax.reproduce            # every configs/reproduce/*.yaml, figures + JSON
#   python -m suspjax.simulate configs/reproduce/thesis_sim1.yaml   # this one, generic figures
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
  - name: iso_c             # beyond the thesis: ride comfort on ISO 8608 class C roads, 72 km/h
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 101, n_roads: 4, tracks: correlated, correlation: 0.5}

controllers:
  - {name: passive, type: passive}
  - {name: flc, type: fuzzy, preset: thesis}   # two thesis FLCs, Table 5.1 as printed, G = 100
