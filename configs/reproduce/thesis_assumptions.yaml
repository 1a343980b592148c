# Thesis, chapter 6: how the verdicts depend on what the thesis leaves open.
# - Step shape and size: the figures with the road inputs are lost. The simulations use
#   5 cm ideal steps; here also a raised-cosine step over 50 ms and a 10 cm step.
# - Table 5.1's (vel NL, defl PL) = PL entry, which breaks the table's antisymmetry (a typo?):
#   the printed table (flc) vs the antisymmetric one (flc_antisym).
# - LQR units: Q = 2·I, R = I with force in N makes force very expensive; the same weights
#   with force in kN (R = 1e-6·I in SI) show that it is the weights' units, not LQR.
#   python -m suspjax.reproduce
model:
  type: front_axle
  linear: false

simulation:
  dt: 0.001
  duration: 4.0
  dtype: float64
  travel_limit: 0.1

scenarios:
  - name: step_5cm              # one 5 cm ideal step, both wheels (the simulations' step)
    road: {type: step, height: 0.05, start: 0.5, rise_time: 0.0}
  - name: step_5cm_smooth       # the same over a 50 ms raised-cosine ramp
    road: {type: step, height: 0.05, start: 0.5, rise_time: 0.05}
  - name: step_10cm             # a 10 cm ideal step (the FLC is nonlinear: size matters)
    road: {type: step, height: 0.10, start: 0.5, rise_time: 0.0}
  - name: right_only_smooth     # 5 cm on the right only, 50 ms ramp
    road: {type: step, height: 0.05, start: 0.5, rise_time: 0.05, side: right}

controllers:
  - {name: passive, type: passive}
  - {name: flc, type: fuzzy, preset: thesis}
  - {name: flc_antisym, type: fuzzy, preset: thesis_antisymmetric}
  - {name: lqr_thesis, type: lqr, weights: thesis}
  - {name: lqr_thesis_kN, type: lqr, weights: user, q_diag: [2, 2, 2, 2, 2, 2, 2, 2], r_diag: [1.0e-6, 1.0e-6]}
