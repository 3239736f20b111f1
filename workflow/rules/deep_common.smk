# Definitions for the deep-RL rules (workflow/rules/deep.smk): the `deep:` settings, the
# envs whose model is available and the (env, algo, setting) cells.
import json
import os
import sys

DEEP = config.get("deep", {})


def _deep_envs():
    """Envs whose model is available (as _fsc_envs: built-in names, family specs or files
    that exist)."""
    from saem_repro.workflow_config import model_source

    shared = os.environ.get("SAEM_REPRO_SHARED_DATA", os.path.join("..", "shared", "data"))
    out = {}
    for i, spec in enumerate(DEEP.get("envs", [])):
        source = model_source(spec["source"], f"deep.envs.{i}.source", shared)
        if source is not None:
            out[spec["name"]] = source
        else:
            print(f"deep: skipping env {spec['name']!r}: model file {source!r} is absent", file=sys.stderr)
    return out


DEEP_ENVS = _deep_envs()
# (env, algo, setting) -> the run's entry of deep.runs
DEEP_CELLS = {
    (env, run["algo"], run["setting"]): run
    for run in DEEP.get("runs", [])
    for env in DEEP_ENVS
    if env in run.get("envs", list(DEEP_ENVS))
}


def _deep_run(w):
    return DEEP_CELLS[(w.denv, w.dalgo, w.dsetting)]
