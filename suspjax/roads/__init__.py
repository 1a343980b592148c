"""Road inputs (SPEC §4): heights in m, positive up, sampled on the simulation grid.

A road for one simulation is an array of shape ``(n_samples, n_wheels)``: the road
height under each wheel (wheel 0 left, wheel 1 right; one wheel for the quarter car;
front left, front right, rear left, rear right for the full car, whose rear wheels see
the front wheels' road ``rear_delay = wheelbase / speed`` later) at the times of
:func:`time_grid` (spacing ``dt / 2``, as RK4 needs). A batch of roads adds a leading
axis (:func:`stack_roads`, :func:`iso8608_batch`) so that
:func:`suspjax.rollout.simulate_batch` runs them all at once.
"""

from suspjax.roads._util import SIDES
from suspjax.roads.deterministic import (
    BUMP_SHAPES,
    SWEEP_METHODS,
    bump,
    double_step,
    obstacle,
    sine_sweep,
    step,
    sweep_phase,
)
from suspjax.roads.grid import stack_roads, time_grid
from suspjax.roads.iso8608 import (
    ISO8608_CLASS_BOUNDS,
    ISO8608_CLASSES,
    ISO8608_N0,
    ISO8608_N_MAX,
    ISO8608_N_MIN,
    SPACINGS,
    TRACKS,
    class_psd,
    class_roughness,
    class_variance,
    iso8608,
    iso8608_batch,
    temporal_psd,
)

__all__ = [
    "BUMP_SHAPES",
    "ISO8608_CLASSES",
    "ISO8608_CLASS_BOUNDS",
    "ISO8608_N0",
    "ISO8608_N_MAX",
    "ISO8608_N_MIN",
    "SIDES",
    "SPACINGS",
    "SWEEP_METHODS",
    "TRACKS",
    "bump",
    "class_psd",
    "class_roughness",
    "class_variance",
    "double_step",
    "iso8608",
    "iso8608_batch",
    "obstacle",
    "sine_sweep",
    "stack_roads",
    "step",
    "sweep_phase",
    "temporal_psd",
    "time_grid",
]
