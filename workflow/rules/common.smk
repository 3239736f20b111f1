# Shared definitions for the rules.
import json
import os

from saem_repro.workflow_config import env_file, resolve_delta, rule_resources, seed_batches
from saem_repro.workflow_config import env_source as config_env_source

ENVS = config["envs"]
SEEDS = config["seeds"]
# The resolved configuration, for the scripts that record it in their provenance.
CONFIG_JSON = json.dumps(config, sort_keys=True, default=str)
# The seeds of each run job of one (env, m); rule gather_runs puts their outputs together.
SEED_BATCHES = seed_batches(SEEDS, config["seeds_per_job"])

# Fig. 1 needs the chain, Fig. 2 Hallway; every env gets its sample-size figure.
FIGURES = (
    (["fig1_chain"] if "chain" in ENVS else [])
    + (["fig2_hallway"] if "hallway" in ENVS else [])
    + [f"sample_size_{env}" for env in ENVS]
)

wildcard_constraints:
    env="|".join(ENVS),
    m=r"\d+",
    batch=r"\d+",


def env_delta(env):
    """The --delta argument of a run: a number ('gamma' is the documented limit)."""
    return resolve_delta(env, ENVS[env].get("delta"), ENVS[env])


def env_source(env):
    """What the run script receives as --env: the source (a built-in name or family spec),
    the .pomdp file, or the built-in name."""
    return config_env_source(env, ENVS[env])


def model_files():
    """Every .pomdp file the configured envs read."""
    return sorted({f for f in (env_file(e, s) for e, s in ENVS.items()) if f is not None})


def res(rule, mem_mb, runtime, threads=1):
    """Resources of ``rule`` (built-in values, overridden by config ``resources.rules``)."""
    return rule_resources(config, rule, mem_mb=mem_mb, runtime=runtime, threads=threads)


def figure_caption(path):
    """The report caption of a figure file (workflow/report/, relative to the rules)."""
    name = os.path.basename(path).rsplit(".", 1)[0]
    stem = "sample_size" if name.startswith("sample_size_") else name
    return f"../report/{stem}.rst"
