# The full car (7 DOF: heave, pitch, roll, four wheels; docs/MODELS.md "Full car"): the
# thesis fuzzy controller on every corner (the thesis's "future expansion"), tuned by gradient
# descent against a ride/handling cost, beside passive, skyhook and LQR on the full linear
# model, on held-out roads. The rear wheels see the front wheels' road wheelbase / speed later.
# Kept small so that it runs in a few minutes on a laptop CPU:
#   python -m suspjax.simulate configs/full_car.yaml   # seeds only, no tuning
#   python -m suspjax.tune configs/full_car.yaml       # tune, evaluate, report
# Every key is documented in docs/CONFIG.md.
model:
  type: full_car            # per corner: the thesis front-axle values; body 1150 kg, l_f 1.2 m, l_r 1.4 m
  linear: false             # sin/cos of pitch and roll

simulation:
  dt: 0.001                 # s, RK4 with zero-order-held control
  duration: 3.0             # s per evaluation road
  dtype: float32
  travel_limit: 0.1         # m

scenarios:                  # evaluation cases (held out from tuning)
  - name: step_both         # a 5 cm step under both front wheels at 0.5 s; the rear 0.26 s later
    road: {type: step, height: 0.05, start: 0.5, rise_time: 0.01, speed: 10.0}
  - name: bump_left         # a 5 cm, 1 m bump under the left wheels only at 36 km/h: pitch and roll
    road: {type: bump, height: 0.05, length: 1.0, speed: 10.0, start: 0.5, side: left}
  - name: iso_c_heldout     # ISO 8608 class C at 72 km/h, seeds the tuner never sees
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 101, n_roads: 4, tracks: correlated, correlation: 0.5}

controllers:
  - {name: passive, type: passive}
  - {name: skyhook, type: skyhook, sky_damping: 2500.0}
  - {name: flc, type: fuzzy, preset: thesis}                             # Table 5.1 on every corner
  - {name: flc_dead_rear_right, type: fuzzy, preset: thesis, fault: dead_rear_right}
  - {name: lqr_physical, type: lqr, weights: physical, body_acc: 1.0, susp_travel: 0.03, tire_deflection: 0.006, force: 1000.0}

tuning:
  seed: 0
  tune:
    - {controller: flc}                 # every fuzzy parameter, from the thesis preset
    - {controller: passive}             # spring and damper rates: a fair passive baseline
  train_roads: {road_class: C, speed: 20.0, tracks: correlated, correlation: 0.5, duration: 2.0, batch: 8}
  optimiser: {name: adam, learning_rate: 0.05, schedule: cosine, clip_norm: 1.0, steps: 40, patience: 20}
  cost: {ride: 1.0, handling: 1.0, travel: 0.5, effort: 0.1, travel_limit: 0.1, force_limit: 3000.0}
  checkpoint_every: 10
