# The thesis's front axle (SPEC §3.2): passive, skyhook, the thesis fuzzy controller, its
# single-controller fault cases and LQR on the thesis's road cases, plus random roads.
# Every key is documented in docs/CONFIG.md. Step heights and times are not given by the
# thesis (figures lost): 5 cm steps are suspjax's choice.
model:
  type: front_axle          # 4 DOF roll plane, thesis §6 parameters
  linear: false             # the thesis's nonlinear (sin/cos) model

simulation:
  dt: 0.001                 # s, RK4 with zero-order-held control
  duration: 5.0             # s
  dtype: float32
  travel_limit: 0.1         # m

scenarios:
  - name: same_bumps        # thesis "same bumps on both wheels": two consecutive steps
    road: {type: double_step, height: 0.05, start: 0.5, second_start: 2.5}
  - name: right_only        # thesis "no bump on the left wheel, a step on the right"
    road: {type: step, height: 0.05, start: 0.5, side: right}
  - name: left_only
    road: {type: step, height: 0.05, start: 0.5, side: left}
  - name: iso_c_20ms        # ISO 8608 class C at 72 km/h, partially correlated tracks
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 1, n_roads: 4, tracks: correlated, correlation: 0.5}

controllers:
  - {name: passive, type: passive}
  - {name: skyhook, type: skyhook, sky_damping: 2500.0}
