# Robust tuning on the thesis's front axle (docs/PREVIEW_ROBUST.md): the same controllers tuned
# on the nominal vehicle and on a distribution of vehicles (a fresh vehicle per training road:
# sprung mass ±20 %, damper rates ±15 %, tire stiffness ±10 %, uniform), then scored on 32
# held-out vehicles (their own seed) over the held-out roads: mean and worst-case cost.
# Measured: robust tuning buys nothing measurable here (nor for the thesis FLC or a wider
# spread); the experiment and its evidence are in docs/PREVIEW_ROBUST.md.
#   python -m suspjax.tune configs/robust.yaml                 # a few minutes on 2 CPU cores
# Every key is documented in docs/CONFIG.md.
model:
  type: front_axle
  linear: false

simulation:
  dt: 0.001
  duration: 4.0
  dtype: float32
  travel_limit: 0.1

scenarios:
  - name: right_only        # a step on the right wheel only (nominal vehicle)
    road: {type: step, height: 0.05, start: 0.5, side: right, rise_time: 0.02}
  - name: iso_c_heldout     # ISO 8608 class C at 72 km/h; the held-out vehicles drive these roads
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 101, n_roads: 8, tracks: correlated, correlation: 0.5}

controllers:
  - {name: passive, type: passive}
  - {name: skyhook, type: skyhook, sky_damping: 2500.0}
  - {name: lqr, type: lqr, weights: physical, body_acc: 1.0, susp_travel: 0.03, tire_deflection: 0.006, force: 1000.0}

tuning:
  seed: 0
  tune:
    - {controller: skyhook, name: skyhook_nominal}              # the nominal vehicle only
    - {controller: skyhook, name: skyhook_robust, robust: true}  # a drawn vehicle per road
    - {controller: lqr, name: lqr_nominal}                       # designed and tuned on nominal
    - {controller: lqr, name: lqr_robust, robust: true}          # designed on nominal, tuned on the spread
  vehicle_distribution:
    sprung_mass: 0.2        # relative half-ranges: factor uniform in [1 − h, 1 + h]
    damping: 0.15           # damping_left and damping_right: one draw for both sides
    tire_stiffness: 0.1
    scale_inertia: true     # the roll inertia follows the sprung mass
    held_out: 32            # held-out vehicles, from held_out_seed (never used in training)
    held_out_seed: 1
    held_out_scenario: iso_c_heldout
  train_roads: {road_class: C, speed: 20.0, tracks: correlated, correlation: 0.5, duration: 3.0, batch: 8}
  optimiser: {name: adam, learning_rate: 0.05, schedule: cosine, clip_norm: 1.0, steps: 80, patience: 40}
  cost: {ride: 1.0, handling: 1.0, travel: 0.5, effort: 0.1, travel_limit: 0.1, force_limit: 3000.0}
  checkpoint_every: 10
