"""Semantic checks and target lists for the Snakemake workflow's configuration.

``config/schema.yaml`` (JSON schema, checked by ``snakemake.utils.validate``) covers types
and ranges; :func:`check_config` adds the rules that need the models, e.g. ``delta > gamma``
per environment. Every message names the offending key.
"""

from __future__ import annotations

from typing import Any

from saem_repro.errors import ConfigError
from saem_repro.models.registry import ENV_NAMES, discount

__all__ = ["ConfigError", "check_schema", "check_config", "resolve_delta", "run_targets"]


def check_schema(config: dict, schema_path) -> None:
    """Validate ``config`` against the JSON schema; raise :class:`ConfigError` naming the key.

    Snakemake's ``validate`` (which the Snakefile calls next, and which fills in the
    schema's defaults) reports the same problems, but as a multi-line dump of the schema;
    this gives the single most relevant error as one line.
    """
    import jsonschema
    import yaml

    with open(schema_path, encoding="utf-8") as fh:
        schema = yaml.safe_load(fh)
    validator = jsonschema.Draft202012Validator(schema)
    error = jsonschema.exceptions.best_match(validator.iter_errors(config))
    if error is not None:
        key = ".".join(str(p) for p in error.absolute_path) or "(top level)"
        raise ConfigError(f"config key '{key}': {error.message}")


def resolve_delta(env: str, delta: Any) -> float:
    """``delta`` as a number: the string ``'gamma'`` means the ``delta = gamma`` limit."""
    return discount(env) if delta == "gamma" else float(delta)


def check_config(config: dict) -> None:
    """Raise :class:`ConfigError` for the first inconsistency that the schema cannot see."""
    if not config.get("seeds"):
        raise ConfigError("config key 'seeds': the seed list is empty")
    envs = config.get("envs") or {}
    if not envs:
        raise ConfigError("config key 'envs': no experiment configured")
    for env, spec in envs.items():
        if env not in ENV_NAMES:
            raise ConfigError(f"config key 'envs.{env}': unknown env (expected one of {sorted(ENV_NAMES)})")
        gamma = discount(env)
        delta = spec["delta"]
        if delta == "gamma":
            if env != "chain":
                raise ConfigError(
                    f"config key 'envs.{env}.delta': 'gamma' (the constant-b limit) is documented for the chain "
                    f"only; use a number in ({gamma}, 1)"
                )
        elif not gamma < float(delta) < 1.0:
            raise ConfigError(
                f"config key 'envs.{env}.delta': {delta} must satisfy gamma = {gamma} < delta < 1"
            )
        for m in spec["ms"]:
            if int(m) <= 0:
                raise ConfigError(f"config key 'envs.{env}.ms': m = {m} must be > 0")
    figs = config["figures"]
    if "chain" in envs and figs["fig1_m"] not in envs["chain"]["ms"]:
        raise ConfigError(f"config key 'figures.fig1_m': {figs['fig1_m']} is not in envs.chain.ms")
    if "hallway" in envs:
        for key in ("fig2_m_thick", "fig2_m_runs"):
            if figs[key] not in envs["hallway"]["ms"]:
                raise ConfigError(f"config key 'figures.{key}': {figs[key]} is not in envs.hallway.ms")
    t1 = config["theorem1"]
    for env, deltas in t1["deltas"].items():
        if env not in envs:
            raise ConfigError(f"config key 'theorem1.deltas.{env}': env is not configured under 'envs'")
        for d in deltas:
            if not discount(env) < float(d) < 1.0:
                raise ConfigError(
                    f"config key 'theorem1.deltas.{env}': {d} must satisfy gamma = {discount(env)} < delta < 1"
                )
        if t1["learned_m"] not in envs[env]["ms"]:
            raise ConfigError(f"config key 'theorem1.learned_m': {t1['learned_m']} is not in envs.{env}.ms")
    if config.get("saem", {}).get("variant") == "finite" and "horizon" not in config["saem"]:
        raise ConfigError("config key 'saem.horizon': required when saem.variant is 'finite'")


def run_targets(config: dict, suffix: str = ".parquet") -> list[str]:
    """Every per-run output path ``results/runs/{env}/m{m}/seed{seed}{suffix}``."""
    return [
        f"results/runs/{env}/m{m}/seed{seed}{suffix}"
        for env, spec in config["envs"].items()
        for m in spec["ms"]
        for seed in config["seeds"]
    ]
