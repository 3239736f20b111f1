"""Semantic checks and target lists for the Snakemake workflow's configuration.

``workflow/schemas/config.schema.yaml`` (JSON schema, checked by ``snakemake.utils.validate``) covers types
and ranges; :func:`check_config` adds the rules that need the models, e.g. ``delta > gamma``
per environment. Every message names the offending key.
"""

from __future__ import annotations

import math
from typing import Any

from saem_repro.errors import ConfigError
from saem_repro.models.registry import ENV_NAMES, discount
from saem_repro.models.registry import resolve_delta as registry_resolve_delta

__all__ = [
    "ConfigError",
    "coerce_config",
    "check_schema",
    "check_config",
    "resolve_profile",
    "output_dirs",
    "env_file",
    "env_source",
    "model_source",
    "env_discount",
    "resolve_delta",
    "run_targets",
    "seed_batches",
    "gather_seed_files",
]

#: Built-in environments the workflow writes as ``data/<name>.pomdp`` (rule ``builtin_model``).
GENERATED_MODELS = ("hallway", "tiger")
#: The profile whose outputs live directly under ``results/`` and ``figures/``.
DEFAULT_PROFILE = "default"
#: Keys whose values stay strings even when they look like numbers.
_STRING_KEYS = {"profile", "file", "schedule"}


def check_schema(config: dict, schema_path) -> None:
    """Validate ``config`` against the JSON schema; raise :class:`ConfigError` naming the key.

    Snakemake's ``validate`` (which the Snakefile calls next, and which fills in the
    schema's defaults) reports the same problems, but as a multi-line dump of the schema;
    this gives the single most relevant error as one line.

    ``integer`` means a whole number written as one: JSON Schema also accepts floats with
    no fractional part (``1e308``, ``5.0``), which would pass here and only fail when a job
    hands ``--m 1e+308`` to the command line, after the workflow has started.
    """
    import jsonschema
    import yaml

    with open(schema_path, encoding="utf-8") as fh:
        schema = yaml.safe_load(fh)
    base = jsonschema.Draft202012Validator
    strict_int = base.TYPE_CHECKER.redefine(
        "integer", lambda _checker, value: isinstance(value, int) and not isinstance(value, bool)
    )
    validator = jsonschema.validators.extend(base, type_checker=strict_int)(schema)
    error = jsonschema.exceptions.best_match(validator.iter_errors(config))
    if error is not None:
        key = ".".join(str(p) for p in error.absolute_path) or "(top level)"
        raise ConfigError(f"config key '{key}': {error.message}")


def coerce_config(config: dict) -> dict:
    """Parse the strings ``snakemake --config`` leaves in ``config`` as YAML, in place.

    ``--config seeds='[0,1,2]'`` arrives as ``['0', '1', '2']`` and ``iterations=50`` may
    arrive as ``'50'``; every string (also inside lists and nested mappings) that YAML
    reads as a number, boolean, list or mapping, or that ``float`` reads as a finite
    number (``1e6``), is replaced by that value, except under
    the keys in ``_STRING_KEYS``. Strings such as ``gamma`` or ``constant:0.5`` stay
    strings (YAML reads them as strings). Returns ``config``.
    """
    import yaml

    def parse(value, key):
        if isinstance(value, str) and key not in _STRING_KEYS:
            try:
                loaded = yaml.safe_load(value)
            except yaml.YAMLError:
                return value
            if loaded is not None and not isinstance(loaded, str):
                return parse(loaded, key)
            try:  # YAML 1.1 reads 1e6 as a string; a number it is
                number = float(value)
            except ValueError:
                return value
            if not math.isfinite(number):
                return value
            return int(number) if number.is_integer() and "." not in value else number
        if isinstance(value, list):
            return [parse(v, key) for v in value]
        if isinstance(value, dict):
            return {k: parse(v, k) for k, v in value.items()}
        return value

    for key in list(config):
        config[key] = parse(config[key], key)
    return config


def _filled(config: dict, schema_path) -> dict:
    """A deep copy of ``config`` with the schema's defaults filled in (as Snakemake does)."""
    import copy

    from snakemake.utils import validate

    out = copy.deepcopy(config)
    validate(out, str(schema_path))
    return out


def resolve_profile(config: dict, default_config_path, schema_path) -> str:
    """The output profile: where this configuration's results and figures go.

    ``default`` (outputs in ``results/``, ``figures/``) only when the configuration *is*
    ``default_config_path`` (after filling schema defaults, ignoring the ``profile`` key);
    a different configuration that did not name its own profile gets
    ``custom-<8 hex digits of a hash of its content>``, so that no other configuration can
    overwrite the committed default outputs. Writes the result to ``config['profile']``.
    """
    import hashlib
    import json

    import yaml

    name = config.get("profile", DEFAULT_PROFILE)
    if name == DEFAULT_PROFILE:
        with open(default_config_path, encoding="utf-8") as fh:
            default = yaml.safe_load(fh)
        mine = _result_keys(_filled(config, schema_path))
        theirs = _result_keys(_filled(default, schema_path))
        if mine != theirs:
            digest = hashlib.sha256(json.dumps(mine, sort_keys=True, default=str).encode()).hexdigest()
            name = f"custom-{digest[:8]}"
    config["profile"] = name
    return name


def _result_keys(config: dict) -> dict:
    """``config`` without ``profile`` and the keys no result depends on (``resources``,
    ``seeds_per_job``): a cluster's batching or memory never moves the outputs elsewhere."""
    from saem_repro.provenance import NON_RESULT_KEYS

    return {k: v for k, v in config.items() if k != "profile" and k not in NON_RESULT_KEYS}


def output_dirs(profile: str) -> tuple[str, str, str]:
    """``(results, figures, logs)`` directories of a profile."""
    if profile == DEFAULT_PROFILE:
        return "results", "figures", "logs"
    return f"results/{profile}", f"figures/{profile}", f"logs/{profile}"


def env_file(env: str, spec: dict) -> str | None:
    """The ``.pomdp`` file a run of ``env`` reads: ``spec['file']``, the generated
    ``data/<env>.pomdp`` of a built-in POMDP, or None (the chain, and a ``source`` entry
    such as ``rocksample:7,8``, are built in code)."""
    if "file" in spec:
        return str(spec["file"])
    if "source" in spec:
        return None
    if env in GENERATED_MODELS:
        return f"data/{env}.pomdp"
    return None


def env_source(env: str, spec: dict) -> str:
    """What a run of ``envs.<env>`` passes as ``--env``: its ``source`` (a built-in name
    or a generated family's spec), its ``.pomdp`` file (:func:`env_file`), or ``env``."""
    return str(spec["source"]) if "source" in spec else env_file(env, spec) or env


def _source_experiment(env: str, spec: dict) -> str:
    """``envs.<env>.source`` checked: a built-in name or a valid family spec."""
    from saem_repro.errors import ArgumentError
    from saem_repro.models.registry import find_experiment

    key = f"config key 'envs.{env}.source'"
    if "file" in spec:
        raise ConfigError(f"{key}: give 'file' or 'source', not both")
    try:
        found = find_experiment(spec["source"])
    except ArgumentError as exc:
        raise ConfigError(f"{key}: {exc}") from None
    if found is None:
        raise ConfigError(
            f"{key}: {spec['source']!r} is neither a built-in name ({', '.join(ENV_NAMES)}) "
            "nor a generated family (rocksample:N,K, gridnav:SIDE); a .pomdp file goes under 'file'"
        )
    return str(spec["source"])


def model_source(source: str, key: str, shared: str) -> str | None:
    """The model a ``source`` entry (``fsc.envs``, ``deep.envs``) names, as the command
    line's ``--env`` takes it: a built-in name (:data:`ENV_NAMES`), a generated family's
    spec (``rocksample:N,K``, ``gridnav:SIDE``: built in code, no file) or a ``.pomdp``
    path, ``{shared}`` replaced by ``shared``. None for a path that does not exist (the
    workflow skips that env); :class:`ConfigError` naming ``key`` for a family spec with
    bad parameters.
    """
    import os

    from saem_repro.errors import ArgumentError
    from saem_repro.models.registry import find_experiment

    source = source.replace("{shared}", shared)
    try:
        if find_experiment(source) is not None:
            return source
    except ArgumentError as exc:
        raise ConfigError(f"config key '{key}': {exc}") from None
    return source if os.path.isfile(source) else None


def env_discount(env: str, spec: dict) -> float:
    """``gamma`` of ``env``: the registry's (built-ins and ``source`` entries), or read
    from an existing ``file``."""
    if "source" in spec:
        return discount(_source_experiment(env, spec))
    path = spec.get("file")
    if path is None or (env in ENV_NAMES and path == f"data/{env}.pomdp"):
        if env not in ENV_NAMES:
            raise ConfigError(
                f"config key 'envs.{env}': unknown env (expected one of {sorted(ENV_NAMES)} or a 'file' entry)"
            )
        return discount(env)
    from pathlib import Path

    from saem_repro.models.pomdp_format import read_pomdp

    if not Path(path).is_file():
        raise ConfigError(f"config key 'envs.{env}.file': {path} does not exist")
    try:
        return float(read_pomdp(path).discount)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"config key 'envs.{env}.file': {exc}") from None


def resolve_delta(env: str, delta: Any, spec: dict | None = None) -> float:
    """``delta`` of the runs of ``envs.<env>`` as a number, by the registry's one rule
    (:func:`saem_repro.models.registry.resolve_delta`, as on the command line): ``'gamma'``
    is the ``delta = gamma`` limit; None (not set) is the experiment's own ``delta`` for a
    built-in read by name (or named by ``source``),
    :func:`~saem_repro.models.registry.default_delta` of the discount for an env with a
    ``file`` entry."""
    spec = spec or {}
    by_name = None if "file" in spec else str(spec.get("source", env))
    return registry_resolve_delta(by_name, delta, gamma=env_discount(env, spec))


def check_config(config: dict) -> None:
    """Raise :class:`ConfigError` for the first inconsistency that the schema cannot see
    (checked in this order: seeds, envs, figures, theorem1, saem)."""
    if not config.get("seeds"):
        raise ConfigError("config key 'seeds': the seed list is empty")
    envs = config.get("envs") or {}
    if not envs:
        raise ConfigError("config key 'envs': no experiment configured")
    for env, spec in envs.items():
        _check_env(env, spec)
    _check_figures(config["figures"], config["seeds"], envs)
    _check_theorem1(config["theorem1"], envs)
    if config.get("saem", {}).get("variant") == "finite" and "horizon" not in config["saem"]:
        raise ConfigError("config key 'saem.horizon': required when saem.variant is 'finite'")


def _check_env(env: str, spec: dict) -> None:
    """``envs.<env>``: a known env or file, ``delta`` in ``(gamma, 1)`` (``'gamma'`` for the
    chain only), every ``m > 0``."""
    gamma = env_discount(env, spec)
    delta = spec.get("delta")
    if delta is None:
        pass  # default_delta: valid for every gamma < 1
    elif delta == "gamma":
        if env != "chain":
            raise ConfigError(
                f"config key 'envs.{env}.delta': 'gamma' (the constant-b limit) is documented for the chain "
                f"only; use a number in ({gamma}, 1)"
            )
    elif not gamma < float(delta) < 1.0:
        raise ConfigError(f"config key 'envs.{env}.delta': {delta} must satisfy gamma = {gamma} < delta < 1")
    for m in spec["ms"]:
        if int(m) <= 0:
            raise ConfigError(f"config key 'envs.{env}.ms': m = {m} must be > 0")


def _check_figures(figs: dict, seeds: list, envs: dict) -> None:
    """``figures``: the curve seeds are run, Fig. 1's and Fig. 2's ``m`` are configured."""
    curve_seeds = figs.get("curve_seeds", [])
    if curve_seeds and not any(s in seeds for s in curve_seeds):
        # Fig. 1/2 draw the configured seeds that were run (all of them with fewer seeds)
        raise ConfigError(f"config key 'figures.curve_seeds': none of {curve_seeds} is in 'seeds'")
    if "chain" in envs and figs["fig1_m"] not in envs["chain"]["ms"]:
        raise ConfigError(f"config key 'figures.fig1_m': {figs['fig1_m']} is not in envs.chain.ms")
    if "hallway" in envs:
        for key in ("fig2_m_thick", "fig2_m_runs"):
            if figs[key] not in envs["hallway"]["ms"]:
                raise ConfigError(f"config key 'figures.{key}': {figs[key]} is not in envs.hallway.ms")


def _check_theorem1(t1: dict, envs: dict) -> None:
    """``theorem1``: its envs are configured, its deltas in ``(gamma, 1)``, its ``learned_m`` run."""
    for env, deltas in t1["deltas"].items():
        if env not in envs:
            raise ConfigError(f"config key 'theorem1.deltas.{env}': env is not configured under 'envs'")
        gamma = env_discount(env, envs[env])
        for d in deltas:
            if not gamma < float(d) < 1.0:
                raise ConfigError(
                    f"config key 'theorem1.deltas.{env}': {d} must satisfy gamma = {gamma} < delta < 1"
                )
        if t1["learned_m"] not in envs[env]["ms"]:
            raise ConfigError(f"config key 'theorem1.learned_m': {t1['learned_m']} is not in envs.{env}.ms")


def run_targets(config: dict, suffix: str = ".parquet", results: str | None = None) -> list[str]:
    """Every per-run output path ``<results>/runs/{env}/m{m}/seed{seed}{suffix}``
    (``results`` defaults to the directory of ``config['profile']``)."""
    if results is None:
        results = output_dirs(config.get("profile", DEFAULT_PROFILE))[0]
    return [
        f"{results}/runs/{env}/m{m}/seed{seed}{suffix}"
        for env, spec in config["envs"].items()
        for m in spec["ms"]
        for seed in config["seeds"]
    ]


def seed_batches(seeds: list[int], per_job: int) -> list[list[int]]:
    """``seeds`` cut into consecutive batches of ``per_job`` (the last one shorter): the
    seeds of each ``run`` job of one (env, m).

    >>> seed_batches([0, 1, 2, 3, 4], 2)
    [[0, 1], [2, 3], [4]]
    """
    if per_job < 1:
        raise ConfigError(f"config key 'seeds_per_job': {per_job} must be >= 1")
    return [list(seeds[i : i + per_job]) for i in range(0, len(seeds), per_job)]


def gather_seed_files(batches, outputs, log=None) -> list[tuple[str, str]]:
    """Copy each of ``outputs`` (per-seed tables and policies) from the batch folder that
    holds a file of that name, its provenance sidecar first; returns ``[(source, dest)]``
    and writes them, one ``source -> dest`` line each, to the file ``log`` when given.

    Byte copies, each moved into place atomically (:func:`saem_repro.io.atomic_path`), so
    a gathered file is exactly the file its run job wrote, whatever the batching; the
    copies get no sidecar of their own (each keeps the one its run wrote). Raises
    :class:`FileNotFoundError` naming the file that no batch holds, before copying it.
    """
    import shutil
    from pathlib import Path

    from saem_repro.io import atomic_path
    from saem_repro.provenance import sidecar_path

    found = {p.name: p for folder in batches for p in Path(folder).iterdir() if p.is_file()}
    done = []
    for dest in map(Path, outputs):
        src = found.get(dest.name)
        if src is None:
            raise FileNotFoundError(
                f"{dest.name} is in none of the batch folders {[str(b) for b in batches]}"
            )
        for a, b in ((sidecar_path(src), sidecar_path(dest)), (src, dest)):
            if a.is_file():
                with atomic_path(b) as tmp:
                    shutil.copyfile(a, tmp)
        done.append((str(src), str(dest)))
    if log is not None:
        Path(log).write_text("".join(f"{a} -> {b}\n" for a, b in done), encoding="utf-8")
    return done


def rule_resources(config: dict, rule: str, *, mem_mb: int, runtime: int, threads: int = 1) -> dict:
    """Resources of one workflow rule: its built-in values, overridden by ``resources.rules.<rule>``.

    ``mem_mb`` (MB) and ``runtime`` (minutes) are Snakemake's standard resources, which the
    SLURM executor turns into ``sbatch --mem`` and ``--time``; ``threads`` becomes
    ``--cpus-per-task`` (and ``NUMBA_NUM_THREADS`` of the runs). No result depends on them.
    The older keys ``resources.run_mem_mb`` / ``run_runtime_min`` still set the ``run`` rule.

    Returns
    -------
    dict
        ``{"mem_mb": int, "runtime": int, "threads": int}``.
    """
    res = config.get("resources") or {}
    chosen = {"mem_mb": mem_mb, "runtime": runtime, "threads": threads}
    if rule == "run":
        chosen["mem_mb"] = res.get("run_mem_mb", mem_mb)
        chosen["runtime"] = res.get("run_runtime_min", runtime)
    chosen.update((res.get("rules") or {}).get(rule) or {})
    return chosen


def check_resource_rules(config: dict, rules) -> None:
    """Refuse a ``resources.rules.<name>`` entry that names no rule of the workflow (a typo)."""
    known = set(rules)
    for name in (config.get("resources") or {}).get("rules") or {}:
        if name not in known:
            raise ConfigError(
                f"config key 'resources.rules.{name}': no rule of that name (rules: {', '.join(sorted(known))})"
            )
