# run 37 screen60/front_axle_screen60.yaml on training-road stream tuning.seed 2 (docs/PERFORMANCE.md, run 37)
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
  - {name: flc, type: fuzzy, preset: thesis}                       # Table 5.1 as printed
  - {name: flc_nb_ns, type: fuzzy, params_from: {file: ../../pair_seeds.json, controller: thesis_nb_ns}}
  - {name: flc_nb_ze, type: fuzzy, params_from: {file: ../../pair_seeds.json, controller: thesis_nb_ze}}
  - {name: flc_nb_ps, type: fuzzy, params_from: {file: ../../pair_seeds.json, controller: thesis_nb_ps}}
  - {name: flc_nb_pb, type: fuzzy, params_from: {file: ../../pair_seeds.json, controller: thesis_nb_pb}}
  - {name: flc_ns_ze, type: fuzzy, params_from: {file: ../../pair_seeds.json, controller: thesis_ns_ze}}
  - {name: flc_ns_ps, type: fuzzy, params_from: {file: ../../pair_seeds.json, controller: thesis_ns_ps}}
  - {name: flc_ns_pb, type: fuzzy, params_from: {file: ../../pair_seeds.json, controller: thesis_ns_pb}}
  - {name: flc_ze_ps, type: fuzzy, params_from: {file: ../../pair_seeds.json, controller: thesis_ze_ps}}
  - {name: flc_ze_pb, type: fuzzy, params_from: {file: ../../pair_seeds.json, controller: thesis_ze_pb}}
  - {name: flc_ps_pb, type: fuzzy, params_from: {file: ../../pair_seeds.json, controller: thesis_ps_pb}}

tuning:
  seed: 2
  tune:
    - {controller: flc}
    - {controller: flc_nb_ns}
    - {controller: flc_nb_ze}
    - {controller: flc_nb_ps}
    - {controller: flc_nb_pb}
    - {controller: flc_ns_ze}
    - {controller: flc_ns_ps}
    - {controller: flc_ns_pb}
    - {controller: flc_ze_ps}
    - {controller: flc_ze_pb}
    - {controller: flc_ps_pb}
  train_roads: {road_class: C, speed: 20.0, tracks: correlated, correlation: 0.5, duration: 3.0, batch: 16}
  optimiser: {name: adam, learning_rate: 0.05, schedule: cosine, clip_norm: 1.0, steps: 60, patience: 40}
  cost: {ride: 1.0, handling: 1.0, travel: 0.5, effort: 0.1, travel_limit: 0.1, force_limit: 3000.0}
  checkpoint_every: 10
