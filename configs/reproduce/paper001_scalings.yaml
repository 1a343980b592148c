# Paper 001: how the fuzzy PD's result depends on the parameters the paper leaves open
# (scaling factors PSF, DSF and the gain ranges of K_P, K_D), on the default obstacle
# (h = 0.035 m at t = 1 s, 72 km/h, 0.5 m raised-cosine ramp). Defaults: psf = 1/0.035 1/m,
# dsf = 1 s/m, K_P in [0, 12000] N/m, K_D in [2000, 6000] N·s/m (docs/CONTROLLERS.md).
#   python -m suspjax.reproduce
model:
  type: quarter_car

simulation:
  dt: 0.001
  duration: 5.0
  dtype: float64
  travel_limit: 0.08

scenarios:
  - name: obstacle_ramp_0.5m
    road: {type: obstacle, height: 0.035, start: 1.0, speed: 20.0, ramp_length: 0.5}

controllers:
  - {name: passive, type: passive}
  - {name: fuzzy_pd, type: fuzzy_pd}                                  # defaults
  - {name: fuzzy_pd_psf_x0.5, type: fuzzy_pd, psf: 14.285714285714286}
  - {name: fuzzy_pd_psf_x2, type: fuzzy_pd, psf: 57.142857142857146}
  - {name: fuzzy_pd_dsf_x0.5, type: fuzzy_pd, dsf: 0.5}
  - {name: fuzzy_pd_dsf_x2, type: fuzzy_pd, dsf: 2.0}
  - {name: fuzzy_pd_kd_low, type: fuzzy_pd, kd_min: 1000.0, kd_max: 3000.0}
  - {name: fuzzy_pd_kd_high, type: fuzzy_pd, kd_min: 3000.0, kd_max: 9000.0}
  - {name: fuzzy_pd_kp_zero, type: fuzzy_pd, kp_min: 0.0, kp_max: 0.0}   # D only (skyhook-like)
  - {name: fuzzy_pd_no_limit, type: fuzzy_pd, force_limit: 100000.0}     # without the ±500 N clip
