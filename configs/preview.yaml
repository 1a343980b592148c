# Preview control on the thesis's front axle (docs/PREVIEW_ROBUST.md): each controller may see
# the road ahead of its wheel (a camera, or the front axle for the rear) and adds a linear
# preview term u = Σ_j g_j·(z_r(t + j·step) − z_r(t)), gains tuned by gradient with the rest.
# Skyhook and LQR are tuned with and without 0.2 s of preview on the same training roads.
#   python -m suspjax.tune configs/preview.yaml                # a few minutes on 2 CPU cores
#   python examples/preview_length.py                          # ride vs preview length table
# Every key is documented in docs/CONFIG.md.
model:
  type: front_axle          # 4 DOF roll plane, thesis §6 parameters
  linear: false

simulation:
  dt: 0.001                 # s; preview steps must be multiples of dt / 2
  duration: 4.0             # s per evaluation road
  dtype: float32
  travel_limit: 0.1         # m

scenarios:                  # evaluation cases (held out from tuning)
  - name: same_bumps        # the thesis's two consecutive steps, smoothed over 20 ms
    road: {type: double_step, height: 0.05, start: 0.5, second_start: 2.5, rise_time: 0.02}
  - name: right_only        # a step on the right wheel only
    road: {type: step, height: 0.05, start: 0.5, side: right, rise_time: 0.02}
  - name: iso_c_heldout     # ISO 8608 class C at 72 km/h, seeds the tuner never sees
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 101, n_roads: 8, tracks: correlated, correlation: 0.5}

controllers:
  - {name: passive, type: passive}
  - {name: skyhook, type: skyhook, sky_damping: 2500.0}
  - {name: skyhook_preview, type: skyhook, sky_damping: 2500.0, preview: {horizon: 0.2, step: 0.01}}
  - {name: lqr, type: lqr, weights: physical, body_acc: 1.0, susp_travel: 0.03, tire_deflection: 0.006, force: 1000.0}
  - {name: lqr_preview, type: lqr, weights: physical, body_acc: 1.0, susp_travel: 0.03, tire_deflection: 0.006, force: 1000.0, preview: {horizon: 0.2, step: 0.01}}

tuning:
  seed: 0
  tune:
    - {controller: skyhook}             # sky_damping and the passive rates
    - {controller: skyhook_preview}     # the same plus the 20 preview gains
    - {controller: lqr}                 # LQR's physical weights (Riccati)
    - {controller: lqr_preview}         # the same plus the preview gains
  train_roads: {road_class: C, speed: 20.0, tracks: correlated, correlation: 0.5, duration: 3.0, batch: 8}
  optimiser: {name: adam, learning_rate: 0.05, schedule: cosine, clip_norm: 1.0, steps: 80, patience: 40}
  cost: {ride: 1.0, handling: 1.0, travel: 0.5, effort: 0.1, travel_limit: 0.1, force_limit: 3000.0}
  checkpoint_every: 10
