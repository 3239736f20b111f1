# Definitions for the FSC rules (workflow/rules/fsc.smk): settings, cells, parameter helpers.
# Settings: config/fsc.yaml, or the file named by SAEM_REPRO_FSC_CONFIG. They live in their
# own file (own schema) so the replication's config/config.yaml stays as it is.
import os
import sys

import yaml

FSC_CONFIG = os.environ.get("SAEM_REPRO_FSC_CONFIG", "config/fsc.yaml")
with open(FSC_CONFIG) as _fh:
    FSC = yaml.safe_load(_fh)
validate(FSC, os.path.join(workflow.basedir, "config", "fsc.schema.yaml"))
FSC_SCHEDULE = FSC.get("schedule") or config["saem"]["schedule"]


def _fsc_envs():
    """Envs whose model is available: built-in names, or files that exist. ``{shared}`` in a
    source is the reference-data folder (SAEM_REPRO_SHARED_DATA, default ../shared/data)."""
    from saem_repro.models import ENV_NAMES

    shared = os.environ.get("SAEM_REPRO_SHARED_DATA", os.path.join("..", "shared", "data"))
    out = {}
    for name, spec in FSC["envs"].items():
        spec = dict(spec, source=spec["source"].replace("{shared}", shared))
        if spec["source"] in ENV_NAMES or os.path.isfile(spec["source"]):
            out[name] = spec
        else:
            print(f"fsc: skipping env {name!r}: model file {spec['source']!r} is absent", file=sys.stderr)
    return out


FSC_ENVS = _fsc_envs()
FSC_SLUG = {}  # file-name slug -> init spec


def _slug(init):
    s = init.replace(":", "_")
    FSC_SLUG[s] = init
    return s


def _fsc_cells():
    """``{(env, init slug, N, m, iterations): n_seeds}``: the main grid, then the extras."""
    cells = {}
    for env, spec in FSC_ENVS.items():
        for n in spec["nodes"]:
            for m, its in spec["iterations"].items():
                cells[(env, _slug(FSC["init"]), n, int(m), its)] = spec.get("seeds", FSC["seeds"])
    for group in FSC.get("extra", []):
        if group["env"] not in FSC_ENVS:
            continue
        for init in group["inits"]:
            for n in group["nodes"]:
                key = (group["env"], _slug(init), n, group["m"], group["iterations"])
                cells[key] = max(cells.get(key, 0), group["seeds"])
    return cells


FSC_CELLS = _fsc_cells()
FSC_GRADIENT = sorted({(env, n) for env, spec in FSC_ENVS.items() for n in spec["nodes"]})


def _fsc_seeds(w):
    n = FSC_CELLS[(w.fenv, w.init, int(w.n), int(w.m), int(w.it))]
    return f"0-{n - 1}"


def _fsc_gradient_setting(w, key):
    """gradient.<key>, or gradient.by_nodes.<N>.<key> when given (large N costs more per step)."""
    by = FSC["gradient"].get("by_nodes", {}).get(int(w.n), {})
    return by.get(key, FSC["gradient"][key])
