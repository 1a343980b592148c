# configs/front_axle.yaml with its FLC tuned through a screen of starts (docs/TUNING.md, "A
# screen of starts"): the thesis preset, and the preset with each pair of its five deflection
# sets narrowed to σ = 3 cm, each tuned for 60 steps on the same training roads; the one with
# the lowest training cost over its last 20 steps is flc_tuned. From the preset alone the tuner
# ends in a higher basin (docs/PERFORMANCE.md, runs 34-38); the screen costs 11 × 60 steps,
# stacked in one step (18 s of tuning here with its compile, run 40; front_axle.yaml's FLC
# tune took 9-14 s in run 38), and kept ZE + PS on four training-road streams of four
# (run 38).
#   python -m suspjax.tune configs/front_axle_screen.yaml
model:
  type: front_axle          # 4 DOF roll plane, thesis §6 parameters
  linear: false             # the thesis's nonlinear (sin/cos) model

simulation:
  dt: 0.001                 # s, RK4 with zero-order-held control
  duration: 5.0             # s per evaluation road
  dtype: float32
  travel_limit: 0.1         # m

scenarios:                  # evaluation cases (held out from tuning)
  - name: same_bumps        # thesis "same bumps on both wheels": two consecutive steps
    road: {type: double_step, height: 0.05, start: 0.5, second_start: 2.5}
  - name: right_only        # thesis "no bump on the left wheel, a step on the right"
    road: {type: step, height: 0.05, start: 0.5, side: right}
  - name: left_only         # ... and vice versa
    road: {type: step, height: 0.05, start: 0.5, side: left}
  - name: iso_c_heldout     # ISO 8608 class C at 72 km/h, seeds the tuner never sees
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 101, n_roads: 8, tracks: correlated, correlation: 0.5}

controllers:
  - {name: passive, type: passive}
  - {name: skyhook, type: skyhook, sky_damping: 2500.0}
  - {name: flc, type: fuzzy, preset: thesis}                       # Table 5.1 as printed
  - {name: flc_antisym, type: fuzzy, preset: thesis_antisymmetric}  # the (vel NL, defl PL) typo fixed
  - {name: flc_dead_right, type: fuzzy, preset: thesis, fault: dead_right}    # thesis §6.4-6.5
  - {name: flc_left_only, type: fuzzy, preset: thesis, fault: single_left}
  - {name: flc_right_only, type: fuzzy, preset: thesis, fault: single_right}
  - {name: lqr_thesis, type: lqr, weights: thesis}          # Q = 2·I, R = I (almost passive)
  - {name: lqr_printed, type: lqr, weights: printed_gain}   # the thesis's printed K (caveat)
  - {name: lqr_physical, type: lqr, weights: physical, body_acc: 1.0, susp_travel: 0.03, tire_deflection: 0.006, force: 1000.0}

tuning:
  seed: 0
  tune:
    - controller: flc                   # every fuzzy parameter, from the best of 11 starts
      screen: {sigma: 0.03, input: 0, sets: 2, steps: 60, rank_over: 20}
    - {controller: passive}             # spring and damper rates: a fair passive baseline
    - {controller: lqr_physical}        # LQR's physical weights through the Riccati solution
  train_roads: {road_class: C, speed: 20.0, tracks: correlated, correlation: 0.5, duration: 3.0, batch: 16}
  optimiser: {name: adam, learning_rate: 0.05, schedule: cosine, clip_norm: 1.0, steps: 150, patience: 40}
  cost: {ride: 1.0, handling: 1.0, travel: 0.5, effort: 0.1, travel_limit: 0.1, force_limit: 3000.0}
  checkpoint_every: 10
