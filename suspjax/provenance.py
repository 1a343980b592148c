"""What a run records so it can be repeated: package versions, platform, config, seeds.

``run.json`` (written by ``simulate`` and ``tune`` beside ``metrics.json``) holds
:func:`run_record`. It has no timestamps or host names, so two runs of the same
config and seed on the same machine write the same record (apart from the command
line when the output folder differs).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
from importlib import metadata
from typing import Any

#: Distributions whose versions change results (numerics, optimiser) or outputs.
PACKAGES = ("suspjax", "jax", "jaxlib", "optax", "numpy", "matplotlib", "pyyaml")


def package_versions() -> dict[str, str]:
    """Installed versions of :data:`PACKAGES` (``"not installed"`` where absent)."""
    out = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def config_digest(cfg: dict) -> str:
    """SHA-256 of the validated config in canonical JSON (key order kept, as validated)."""
    text = json.dumps(cfg, sort_keys=True, separators=(",", ":"), default=list)
    return hashlib.sha256(text.encode()).hexdigest()


def seeds(cfg: dict) -> dict[str, Any]:
    """Every seed the config uses: training roads and each random scenario."""
    out: dict[str, Any] = {}
    if cfg.get("tuning", {}).get("tune"):
        out["tuning"] = cfg["tuning"]["seed"]
    for scenario in cfg.get("scenarios", ()):
        if "seed" in scenario["road"]:
            out[f"scenario:{scenario['name']}"] = scenario["road"]["seed"]
    return out


def run_record(cfg: dict, command: str, argv: list[str] | None = None) -> dict[str, Any]:
    """The provenance of one run (see the module docstring)."""
    import jax

    return {
        "command": command,
        "argv": list(sys.argv[1:] if argv is None else argv),
        "versions": package_versions(),
        "python": platform.python_version(),
        "platform": f"{platform.system()} {platform.machine()}",
        "jax_backend": jax.default_backend(),
        "jax_devices": [str(d.device_kind) for d in jax.devices()],
        "x64": bool(jax.config.jax_enable_x64),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        # LLVM at optimisation level 0 (JAX_DISABLE_MOST_OPTIMIZATIONS): rounding may differ
        "jax_disable_most_optimizations": bool(jax.config.read("jax_disable_most_optimizations")),
        "seeds": seeds(cfg),
        "config_sha256": config_digest(cfg),
        "config": cfg,
    }
