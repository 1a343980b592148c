"""The README's library example: a model, a batch of roads, a controller, one simulation,
its metrics, and a few tuning steps. Run: python examples/quickstart.py"""

import jax
import optax

import suspjax as sj
from suspjax.controllers import fuzzy_controller, passive, thesis_params
from suspjax.cost import CostSpec, CostWeights, references_from
from suspjax.parameterise import fuzzy_tunable, split
from suspjax.tuning import make_loss

model = sj.front_axle()  # thesis front axle, nonlinear roll plane
vehicle = model.default_params()
dt = 1e-3
t = sj.roads.time_grid(2.0, dt)  # samples every dt/2 (RK4 half steps)
roads = sj.roads.iso8608_batch(
    jax.random.PRNGKey(0), t, 8, road_class="C", speed=20.0, tracks="correlated", correlation=0.5
)  # (8, 4001, 2)

controller, params = fuzzy_controller(), thesis_params("thesis")  # two thesis FLCs
result = jax.jit(lambda p, r: sj.simulate_batch(model, vehicle, controller, p, r, dt))(
    params, roads
)
scores = sj.metrics_batch(result, model=model, vehicle=vehicle, dt=dt)
print("FLC Wk RMS body acc, left:", float(scores["rms_body_acc_wk_left"].mean()), "m/s²")

# A few gradient steps on every fuzzy parameter, against the ride/handling cost
# normalised by the passive suspension on the same roads.
passive_out = sj.simulate_batch(model, vehicle, passive(), (), roads, dt).outputs
refs = references_from(passive_out, model.static_tire_load(vehicle), dt, skip=0.5)
cost = CostSpec(CostWeights(), refs, skip=0.5)
tunable = fuzzy_tunable(params, free=("centres", "widths", "rule_outputs", "output_gain"))
loss = jax.jit(
    jax.value_and_grad(make_loss(model, controller, tunable, vehicle, dt, cost), has_aux=True)
)
theta, _ = split(tunable.raw, tunable.free)
opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(0.02))
state = opt.init(theta)
for step in range(5):
    (value, terms), grads = loss(theta, roads)
    updates, state = opt.update(grads, state)
    theta = optax.apply_updates(theta, updates)
    print(f"step {step}: cost {float(value):.4f} (passive = 2.5)")
