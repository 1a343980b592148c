# Paper 001's quarter car (SPEC §3.1): passive vs the fuzzy PD on its raised obstacle
# (h = 0.035 m met at t = 1 s at 72 km/h; the ramp length is not given by the paper — 0.5 m
# here, a parameter), plus the thesis's Gaussian FLC, skyhook and LQR; the fuzzy PD, the FLC,
# the passive rates and LQR are then tuned on ISO 8608 roads and scored on held-out ones.
#   python -m suspjax.simulate configs/quarter_car.yaml
#   python -m suspjax.tune configs/quarter_car.yaml
model:
  type: quarter_car

simulation:
  dt: 0.001
  duration: 4.0
  dtype: float32
  travel_limit: 0.08

scenarios:
  - name: obstacle          # paper 001, figures 4-7
    road: {type: obstacle, height: 0.035, start: 1.0, speed: 20.0, ramp_length: 0.5}
  - name: bump              # a 5 cm, 2 m half-cosine bump at 36 km/h
    road: {type: bump, height: 0.05, length: 2.0, speed: 10.0, start: 0.5}
  - name: iso_c_heldout     # ISO 8608 class C, seeds the tuner never sees
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 101, n_roads: 8}

controllers:
  - {name: passive, type: passive}
  - {name: fuzzy_pd, type: fuzzy_pd}            # paper 001; defaults documented in docs/CONTROLLERS.md
  - {name: flc, type: fuzzy, preset: thesis}     # the thesis's Gaussian FLC on one wheel
  - {name: skyhook, type: skyhook, sky_damping: 1500.0}
  - {name: lqr_physical, type: lqr, weights: physical}

tuning:
  seed: 0
  tune:
    - {controller: fuzzy_pd}
    - {controller: flc}
    - {controller: passive}
    - {controller: lqr_physical}
  train_roads: {road_class: C, speed: 20.0, duration: 3.0, batch: 16}
  optimiser: {name: adam, learning_rate: 0.05, schedule: cosine, clip_norm: 1.0, steps: 100, patience: 40}
  cost: {ride: 1.0, handling: 1.0, travel: 0.5, effort: 0.1, travel_limit: 0.08, force_limit: 500.0}
  checkpoint_every: 10
