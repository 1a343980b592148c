# configs/front_axle.yaml with four FLC seeds whose input scalings put the universes near the travel range (docs/PERFORMANCE.md, run 36); skyhook, LQRs, faults and their tunings left out
# The thesis's front axle (SPEC §3.2): the thesis fuzzy controller (one per wheel) tuned by
# gradient descent against a ride/handling cost, beside passive, skyhook and LQR — seeds and
# tuned baselines — on the thesis's road cases and held-out ISO 8608 roads.
#   python -m suspjax.simulate configs/front_axle.yaml   # seeds only, no tuning
#   python -m suspjax.tune configs/front_axle.yaml       # tune, evaluate, report
# Every key is documented in docs/CONFIG.md. The thesis gives no step heights or times
# (its figures are lost): 5 cm steps at 0.5 s are suspjax's choice.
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
  - {name: flc_s20_4_g10, type: fuzzy, preset: thesis, input_scaling: [20.0, 4.0], output_gain: 10.0}
  - {name: flc_s50_10_g5, type: fuzzy, preset: thesis, input_scaling: [50.0, 10.0], output_gain: 5.0}
  - {name: flc_s10_2_g20, type: fuzzy, preset: thesis, input_scaling: [10.0, 2.0], output_gain: 20.0}
  - {name: flc_s20_1_g10, type: fuzzy, preset: thesis, input_scaling: [20.0, 1.0], output_gain: 10.0}

tuning:
  seed: 0
  tune:
    - {controller: flc}
    - {controller: flc_s20_4_g10}
    - {controller: flc_s50_10_g5}
    - {controller: flc_s10_2_g20}
    - {controller: flc_s20_1_g10}
  train_roads: {road_class: C, speed: 20.0, tracks: correlated, correlation: 0.5, duration: 3.0, batch: 16}
  optimiser: {name: adam, learning_rate: 0.05, schedule: cosine, clip_norm: 1.0, steps: 150, patience: 40}
  cost: {ride: 1.0, handling: 1.0, travel: 0.5, effort: 0.1, travel_limit: 0.1, force_limit: 3000.0}
  checkpoint_every: 10
