# Paper 001 (fuzzy PD on a quarter car), Figs. 4–7: body displacement, body acceleration,
# suspension deflection and control force, passive ("No Control") vs fuzzy PD, on the
# paper's obstacle: the road rises by h = 0.035 m at t = 1 s at V = 72 km/h and stays raised.
# The ramp's shape and length are not given (Fig. 2 is lost): a raised cosine over
# ramp_length metres, 0.5 m by default (suspjax's choice), and 0 m (ideal step) and 2 m to
# show how the result depends on it. The fuzzy PD's scaling factors and gain ranges are not
# given either: suspjax's defaults (docs/CONTROLLERS.md); paper001_scalings.yaml varies them.
#   python -m suspjax.reproduce
model:
  type: quarter_car         # paper 001, Table 1

simulation:
  dt: 0.001
  duration: 5.0             # s, the paper's figures run to about 5 s
  dtype: float64
  travel_limit: 0.08

scenarios:
  - name: obstacle_ramp_0.5m      # the default assumption
    road: {type: obstacle, height: 0.035, start: 1.0, speed: 20.0, ramp_length: 0.5}
  - name: obstacle_ramp_0m        # an ideal step
    road: {type: obstacle, height: 0.035, start: 1.0, speed: 20.0, ramp_length: 0.0}
  - name: obstacle_ramp_2m        # a gentler ramp (0.1 s)
    road: {type: obstacle, height: 0.035, start: 1.0, speed: 20.0, ramp_length: 2.0}

controllers:
  - {name: passive, type: passive}     # the paper's "No Control"
  - {name: fuzzy_pd, type: fuzzy_pd}   # the paper's fuzzy PD, force clipped at ±500 N
