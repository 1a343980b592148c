# Paper 001's quarter car (SPEC §3.1) on its raised obstacle: h = 0.035 m met at t = 1 s
# at 72 km/h; the ramp length is not given by the paper (0.5 m here, a parameter).
model:
  type: quarter_car

simulation:
  dt: 0.001
  duration: 4.0
  dtype: float32
  travel_limit: 0.08

scenarios:
  - name: obstacle
    road: {type: obstacle, height: 0.035, start: 1.0, speed: 20.0, ramp_length: 0.5}
  - name: iso_c_20ms
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 1, n_roads: 4}

controllers:
  - {name: passive, type: passive}
  - {name: skyhook, type: skyhook, sky_damping: 1500.0}
