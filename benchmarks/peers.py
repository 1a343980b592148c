"""The same closed loop written as a Python user would today, timed beside suspjax.fast.

Closed loop: front axle (thesis nonlinear model, §6 parameters), two thesis FLCs (Table 5.1
as printed, Gaussian sets σ = 1, gain 100, u = −G·y), RK4, dt = 1e-3, zero-order hold,
metrics accumulated as it runs (RMS and Wk-weighted RMS body acceleration, RMS travel,
RMS tire-load ratio, RMS force per corner).

Peers:

(a) scikit-fuzzy's control API (``ControlSystemSimulation.compute()`` per wheel per step)
    inside a Python RK4 loop, one road. scikit-fuzzy has no singleton centre-average: the
    outputs are triangles around the singletons (NL −150 … PL 150, half-width 75), product
    AND (``and_func=np.multiply``), min implication (clipping), max aggregation and centroid
    defuzzification on a 1-unit grid — a different function from the thesis's; both the
    inference and the closed loop differences are reported.
(b) numpy, vectorised over roads (state as ``(B,)`` float64 arrays, the separable
    centre-average, the same Wk filter), with a Python loop over time.
(c) suspjax.fast, the same closed loop in the same process.

    python benchmarks/peers.py [--quick] [--flag]
"""

from __future__ import annotations

import math
import sys
import time

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:], doc=__doc__, options={})

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _common import machine, table, timed, write_json  # noqa: E402

from suspjax import fast, front_axle  # noqa: E402
from suspjax.controllers import fuzzy  # noqa: E402
from suspjax.iso2631 import _normal_form  # noqa: E402

DT = 1e-3
P = front_axle().default_params()
SEED = fuzzy.thesis_params()
CENTRES = [np.asarray(c, float) for c in SEED.centres]
WIDTHS = [np.asarray(w, float) for w in SEED.widths]
RULES = np.asarray(SEED.rule_outputs, float)  # [defl, vel]
GAIN = float(SEED.output_gain)
SECTIONS = _normal_form(DT)
STATIC = (
    P.sprung_mass * 9.81 * P.half_track_right / (P.half_track_left + P.half_track_right)
    + P.unsprung_mass_left * 9.81,
    P.sprung_mass * 9.81 * P.half_track_left / (P.half_track_left + P.half_track_right)
    + P.unsprung_mass_right * 9.81,
)


def rhs(s, u, road):
    """Front-axle derivative (SPEC §3.2) for states as tuples of arrays (or floats)."""
    z, phi, zul, zur, vz, vphi, vul, vur = s
    a, b = P.half_track_left, P.half_track_right
    sn, cs = np.sin(phi), np.cos(phi)
    zsl, zsr = z + a * sn, z - b * sn
    vsl, vsr = vz + a * cs * vphi, vz - b * cs * vphi
    fl = -P.spring_stiffness_left * (zsl - zul) - P.damping_left * (vsl - vul) + u[0]
    fr = -P.spring_stiffness_right * (zsr - zur) - P.damping_right * (vsr - vur) + u[1]
    ftl = -P.tire_stiffness_left * (zul - road[0])
    ftr = -P.tire_stiffness_right * (zur - road[1])
    acc = (
        (fl + fr) / P.sprung_mass,
        (a * fl - b * fr) * cs / P.roll_inertia,
        (ftl - fl) / P.unsprung_mass_left,
        (ftr - fr) / P.unsprung_mass_right,
    )
    return (vz, vphi, vul, vur) + acc, (ftl, ftr), (zsl - zul, zsr - zur, vsl - vul, vsr - vur)


def body_acc(s, d):
    a, b = P.half_track_left, P.half_track_right
    sn, cs = np.sin(s[1]), np.cos(s[1])
    rot = cs * d[5] - sn * s[5] ** 2
    return d[4] + a * rot, d[4] - b * rot


def rk4(s, u, r0, rh, r1):
    def shift(x, k, h):
        return tuple(xi + h * ki for xi, ki in zip(x, k, strict=True))

    k1 = rhs(s, u, r0)[0]
    k2 = rhs(shift(s, k1, 0.5 * DT), u, rh)[0]
    k3 = rhs(shift(s, k2, 0.5 * DT), u, rh)[0]
    k4 = rhs(shift(s, k3, DT), u, r1)[0]
    return tuple(
        x + DT / 6.0 * (a + 2 * b_ + 2 * c + d)
        for x, a, b_, c, d in zip(s, k1, k2, k3, k4, strict=True)
    )


def flc_numpy(defl, vel):
    """The thesis centre-average, separable and max-shifted, vectorised (numpy)."""
    out = []
    for x, c, w in ((defl, CENTRES[0], WIDTHS[0]), (vel, CENTRES[1], WIDTHS[1])):
        x = np.clip(x, c.min(), c.max())
        logs = -0.5 * ((x[..., None] - c) / w) ** 2
        e = np.exp(logs - logs.max(axis=-1, keepdims=True))
        out.append(e / e.sum(axis=-1, keepdims=True))
    y = np.einsum("...i,ij,...j->...", out[0], RULES, out[1])
    return -GAIN * y


class Metrics:
    """Running sums (the same definitions as suspjax.metrics, no skip)."""

    def __init__(self, shape):
        self.n = 0
        self.sums = {
            k: [np.zeros(shape), np.zeros(shape)] for k in ("acc", "wk", "defl", "tire", "force")
        }
        self.wk = [[np.zeros(shape) for _ in range(2 * len(SECTIONS))] for _ in range(2)]

    def add(self, acc, defl, tire, force):
        self.n += 1
        for c in range(2):
            u = acc[c]
            st = self.wk[c]
            for i, (sigma, omega, c1, c2, d) in enumerate(SECTIONS):
                x1, x2 = st[2 * i], st[2 * i + 1]
                y = c1 * x1 + c2 * x2 + d * u
                st[2 * i], st[2 * i + 1] = sigma * x1 - omega * x2 + u, omega * x1 + sigma * x2
                u = y
            for key, v in (
                ("acc", acc[c]),
                ("wk", u),
                ("defl", defl[c]),
                ("tire", tire[c] / STATIC[c]),
                ("force", force[c]),
            ):
                self.sums[key][c] = self.sums[key][c] + v * v

    def rms(self):
        return {k: [np.sqrt(v[c] / self.n) for c in range(2)] for k, v in self.sums.items()}


def closed_loop_numpy(roads, controller):
    """roads: (B, 2 n + 1, 2) float64 -> (final state, metrics); Python loop over time."""
    n_roads, n_samples = roads.shape[:2]
    n = (n_samples - 1) // 2
    s = tuple(np.zeros(n_roads) for _ in range(8))
    metrics = Metrics(n_roads)
    for k in range(n):
        r0 = (roads[:, 2 * k, 0], roads[:, 2 * k, 1])
        rh = (roads[:, 2 * k + 1, 0], roads[:, 2 * k + 1, 1])
        r1 = (roads[:, 2 * k + 2, 0], roads[:, 2 * k + 2, 1])
        _, _, (dl, dr, vl, vr) = rhs(s, (0.0, 0.0), r0)
        u = (controller(dl, vl), controller(dr, vr))
        d, tire, (dl, dr, _, _) = rhs(s, u, r0)
        metrics.add(body_acc(s, d), (dl, dr), tire, u)
        s = rk4(s, u, r0, rh, r1)
    return s, metrics.rms()


def skfuzzy_controller():
    from skfuzzy import control as ctrl
    from skfuzzy import membership as mf

    defl = ctrl.Antecedent(np.linspace(-2.5, 2.5, 501), "defl")
    vel = ctrl.Antecedent(np.linspace(-5.0, 5.0, 1001), "vel")
    force = ctrl.Consequent(np.arange(-225.0, 226.0, 1.0), "force")
    labels = ("NL", "NS", "Z", "PS", "PL")
    for ant, c, w in ((defl, CENTRES[0], WIDTHS[0]), (vel, CENTRES[1], WIDTHS[1])):
        for lab, cj, wj in zip(labels, c, w, strict=True):
            ant[lab] = mf.gaussmf(ant.universe, cj, wj)
    for lab, v in zip(labels, (-150.0, -75.0, 0.0, 75.0, 150.0), strict=True):
        force[lab] = mf.trimf(force.universe, [v - 75.0, v, v + 75.0])
    level = {-150.0: "NL", -75.0: "NS", 0.0: "Z", 75.0: "PS", 150.0: "PL"}
    rules = [
        ctrl.Rule(
            defl[labels[i]] & vel[labels[j]], force[level[float(RULES[i, j])]], and_func=np.multiply
        )
        for i in range(5)
        for j in range(5)
    ]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), cache=False)

    def compute(x_defl, x_vel):
        out = np.empty_like(np.atleast_1d(x_defl), dtype=float)
        for i, (a, b) in enumerate(zip(np.atleast_1d(x_defl), np.atleast_1d(x_vel), strict=True)):
            sim.input["defl"] = float(a)
            sim.input["vel"] = float(b)
            sim.compute()
            out[i] = -GAIN * sim.output["force"]
        return out

    return compute


def roads_for(n_roads, duration):
    return np.asarray(
        fast.iso8608_batch(
            jax.random.PRNGKey(0),
            duration,
            DT,
            n_roads,
            road_class="C",
            speed=20.0,
            tracks="correlated",
            correlation=0.5,
            dtype=jnp.float32,
        ),
        dtype=np.float64,
    )


def fast_rate(n_roads, duration, dtype=jnp.float32, repeats=3):
    roads = jnp.asarray(roads_for(n_roads, duration), dtype)
    params = fuzzy.thesis_params(dtype=dtype)
    run = jax.jit(
        lambda r: (
            fast.simulate(fast.front_axle(), P, fast.fuzzy_controller(), params, r, DT).metrics
        )
    )
    t = timed(run, roads, repeats=repeats)
    n = int(round(duration / DT))
    return n_roads * n / t["wall_s"], n_roads * n / t["cpu_s"], run(roads)


def main():
    quick = OPTS["quick"]
    rows = []
    # (a) scikit-fuzzy, one road
    sk = skfuzzy_controller()
    sk_steps = 30 if quick else 100
    roads = roads_for(1, sk_steps * DT)
    grid_d, grid_v = np.meshgrid(np.linspace(-2.5, 2.5, 21), np.linspace(-5, 5, 21))
    diff = np.max(
        np.abs(sk(grid_d.ravel(), grid_v.ravel()) - flc_numpy(grid_d.ravel(), grid_v.ravel()))
    )
    c0, t0 = time.process_time(), time.perf_counter()
    s_sk, m_sk = closed_loop_numpy(roads, sk)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    s_np, _ = closed_loop_numpy(roads, flc_numpy)
    rows.append(
        {
            "row": "(a) scikit-fuzzy control API + Python RK4",
            "B": 1,
            "steps": sk_steps,
            "road_steps_per_s": sk_steps / wall,
            "road_steps_per_cpu_s": sk_steps / cpu,
            "inference_max_abs_diff_N": diff,
            "closed_loop_body_heave_diff_m": float(abs(s_sk[0][0] - s_np[0][0])),
        }
    )
    print(rows[-1], flush=True)
    # (b) numpy, vectorised over roads
    plan = {1: 5.0, 64: 5.0, 1024: 1.0, 8192: 0.25}
    if quick:
        plan = {1: 1.0, 64: 1.0, 1024: 0.2}
    for n_roads, duration in plan.items():
        roads = roads_for(n_roads, duration)
        n = int(round(duration / DT))
        c0, t0 = time.process_time(), time.perf_counter()
        closed_loop_numpy(roads, flc_numpy)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        rows.append(
            {
                "row": "(b) numpy vectorised over roads, Python time loop (float64)",
                "B": n_roads,
                "steps": n,
                "road_steps_per_s": n_roads * n / wall,
                "road_steps_per_cpu_s": n_roads * n / cpu,
            }
        )
        print(rows[-1], flush=True)
    # equivalence of (b) and (c) in float64 on a short run
    jax.config.update("jax_enable_x64", True)
    roads = roads_for(4, 0.5)
    _, m_np = closed_loop_numpy(roads, flc_numpy)
    params = fuzzy.thesis_params(dtype=jnp.float64)
    m_fast = fast.simulate(
        fast.front_axle(), P, fast.fuzzy_controller(), params, jnp.asarray(roads), DT
    ).metrics
    agree = max(
        float(
            np.max(
                np.abs(m_np["wk"][0] - np.asarray(m_fast["rms_body_acc_wk_left"]))
                / np.asarray(m_fast["rms_body_acc_wk_left"])
            )
        ),
        float(
            np.max(
                np.abs(m_np["force"][1] - np.asarray(m_fast["rms_force_right"]))
                / np.asarray(m_fast["rms_force_right"])
            )
        ),
    )
    jax.config.update("jax_enable_x64", False)
    # (c) suspjax.fast in the same process
    for n_roads in (1, 64, 1024) if quick else (1, 64, 1024, 8192):
        rate, rate_cpu, _ = fast_rate(
            n_roads, 5.0 if not quick else 1.0, repeats=2 if n_roads >= 8192 else 3
        )
        rows.append(
            {
                "row": "(c) suspjax.fast (float32)",
                "B": n_roads,
                "steps": 5000 if not quick else 1000,
                "road_steps_per_s": rate,
                "road_steps_per_cpu_s": rate_cpu,
            }
        )
        print(rows[-1], flush=True)
    fast_by_b = {r["B"]: r["road_steps_per_cpu_s"] for r in rows if r["row"].startswith("(c)")}
    for r in rows:
        r["fast_speedup_cpu"] = fast_by_b.get(r["B"], math.nan) / r["road_steps_per_cpu_s"]
    payload = {
        "machine": machine(),
        "options": OPTS,
        "rows": rows,
        "numpy_vs_fast_float64_max_rel_diff": agree,
    }
    write_json("peers", payload)
    print(
        table(
            rows,
            [
                ("row", "implementation"),
                ("B", "B"),
                ("steps", "steps timed"),
                ("road_steps_per_s", "road-steps/s"),
                ("road_steps_per_cpu_s", "road-steps/CPU-s"),
                ("fast_speedup_cpu", "suspjax.fast ×"),
            ],
        )
    )
    print("numpy (b) vs suspjax.fast, float64, max relative metric difference:", agree)


if __name__ == "__main__":
    main()
