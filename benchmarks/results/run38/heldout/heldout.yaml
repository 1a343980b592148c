# run 38 (python -m suspjax.tune, tuning.tune empty: only scored): every stream's tuned and screened FLC (16 and 4 roads per step) on the held-out roads
# at configs/front_axle.yaml's cost scale (tuning.seed 0's references), for screen_vs_cma.py
model:
  type: front_axle
  linear: false
simulation:
  dt: 0.001
  duration: 5.0
  dtype: float32
  travel_limit: 0.1
scenarios:
- name: iso_c_heldout
  road:
    type: iso8608
    road_class: C
    speed: 20.0
    seed: 101
    n_roads: 8
    tracks: correlated
    correlation: 0.5
controllers:
- name: passive
  type: passive
- name: screen_seed0_flc_tuned
  type: fuzzy
  params_from:
    file: ../screen/seed0/out/params.json
    controller: flc_tuned
- name: screen_seed0_flc_screened
  type: fuzzy
  params_from:
    file: ../screen/seed0/out/params.json
    controller: flc_screened
- name: screen_seed1_flc_tuned
  type: fuzzy
  params_from:
    file: ../screen/seed1/out/params.json
    controller: flc_tuned
- name: screen_seed1_flc_screened
  type: fuzzy
  params_from:
    file: ../screen/seed1/out/params.json
    controller: flc_screened
- name: screen_seed2_flc_tuned
  type: fuzzy
  params_from:
    file: ../screen/seed2/out/params.json
    controller: flc_tuned
- name: screen_seed2_flc_screened
  type: fuzzy
  params_from:
    file: ../screen/seed2/out/params.json
    controller: flc_screened
- name: screen_seed3_flc_tuned
  type: fuzzy
  params_from:
    file: ../screen/seed3/out/params.json
    controller: flc_tuned
- name: screen_seed3_flc_screened
  type: fuzzy
  params_from:
    file: ../screen/seed3/out/params.json
    controller: flc_screened
- name: screen4_seed0_flc_tuned
  type: fuzzy
  params_from:
    file: ../screen4/seed0/out/params.json
    controller: flc_tuned
- name: screen4_seed0_flc_screened
  type: fuzzy
  params_from:
    file: ../screen4/seed0/out/params.json
    controller: flc_screened
- name: screen4_seed1_flc_tuned
  type: fuzzy
  params_from:
    file: ../screen4/seed1/out/params.json
    controller: flc_tuned
- name: screen4_seed1_flc_screened
  type: fuzzy
  params_from:
    file: ../screen4/seed1/out/params.json
    controller: flc_screened
- name: screen4_seed2_flc_tuned
  type: fuzzy
  params_from:
    file: ../screen4/seed2/out/params.json
    controller: flc_tuned
- name: screen4_seed2_flc_screened
  type: fuzzy
  params_from:
    file: ../screen4/seed2/out/params.json
    controller: flc_screened
- name: screen4_seed3_flc_tuned
  type: fuzzy
  params_from:
    file: ../screen4/seed3/out/params.json
    controller: flc_tuned
- name: screen4_seed3_flc_screened
  type: fuzzy
  params_from:
    file: ../screen4/seed3/out/params.json
    controller: flc_screened
tuning:
  seed: 0
  tune: []
  train_roads:
    road_class: C
    speed: 20.0
    tracks: correlated
    correlation: 0.5
    duration: 3.0
    batch: 16
  optimiser:
    name: adam
    learning_rate: 0.05
    schedule: cosine
    clip_norm: 1.0
    steps: 150
    patience: 40
  cost:
    ride: 1.0
    handling: 1.0
    travel: 0.5
    effort: 0.1
    travel_limit: 0.1
    force_limit: 3000.0
  checkpoint_every: 10
figures: false
