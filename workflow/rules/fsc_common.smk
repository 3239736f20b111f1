# Definitions for the FSC rules (workflow/rules/fsc.smk): settings, cells, parameter helpers.
# Settings: the `fsc:` section of the configuration (config/config.yaml, validated with the
# rest by workflow/schemas/config.schema.yaml). Its tables are lists in the file; here they
# become the mappings the rules look up.
import os
import sys


def _fsc_settings(section):
    """The ``fsc`` section with its lists as mappings: ``envs`` by name (each env's
    ``cells`` as ``iterations`` and ``seeds_by_m`` by m), ``prior_by_nodes`` and
    ``gradient.by_nodes`` by N."""
    out = dict(section)
    out["envs"] = {
        spec["name"]: {
            **{k: v for k, v in spec.items() if k not in ("name", "cells")},
            "iterations": {int(c["m"]): int(c["iterations"]) for c in spec["cells"]},
            "seeds_by_m": {int(c["m"]): int(c["seeds"]) for c in spec["cells"] if "seeds" in c},
        }
        for spec in section.get("envs", [])
    }
    out["prior_by_nodes"] = {int(e["nodes"]): float(e["prior"]) for e in section.get("prior_by_nodes", [])}
    gradient = dict(section.get("gradient", {}))
    gradient["by_nodes"] = {
        int(e["nodes"]): {k: v for k, v in e.items() if k != "nodes"} for e in gradient.get("by_nodes", [])
    }
    out["gradient"] = gradient
    return out


FSC = _fsc_settings(config.get("fsc", {}))
FSC_SCHEDULE = FSC.get("schedule") or config["saem"]["schedule"]


def _fsc_envs():
    """Envs whose model is available: built-in names and family specs (model_source), or
    files that exist. ``{shared}`` in a source is the reference-data folder
    (SAEM_REPRO_SHARED_DATA, default ../shared/data)."""
    from saem_repro.workflow_config import model_source

    shared = os.environ.get("SAEM_REPRO_SHARED_DATA", os.path.join("..", "shared", "data"))
    out = {}
    for name, spec in FSC.get("envs", {}).items():
        source = model_source(spec["source"], f"fsc.envs.{name}.source", shared)
        if source is not None:
            out[name] = dict(spec, source=source)
        else:
            print(f"fsc: skipping env {name!r}: model file {spec['source']!r} is absent", file=sys.stderr)
    return out


FSC_ENVS = _fsc_envs()
# The learner settings of a cell: the main grid's (top level of the file), or an extra
# group's variant overriding some of them. prior_until and select_at are fractions of the
# run's iterations.
FSC_SETTING_KEYS = ("init", "prior", "prior_until", "restarts", "select_at")
FSC_MAIN = {
    "init": FSC.get("init", "dirichlet:1"),
    "prior": float(FSC.get("prior", 0.0)),
    "prior_by_nodes": FSC["prior_by_nodes"],
    "prior_until": FSC.get("prior_until"),
    "restarts": int(FSC.get("restarts", 1)),
    "select_at": float(FSC.get("select_at", 0.25)),
}
FSC_SLUG = {}  # file-name slug -> settings


def _slug(settings):
    """File-name slug of a settings dict: the init, then only what differs from no prior and one run."""
    s = settings["init"].replace(":", "_")
    if settings["prior"] > 0:
        s += f"-p{settings['prior']:g}" + (f"u{settings['prior_until']:g}" if settings["prior_until"] else "")
        by = settings.get("prior_by_nodes") or {}
        s += "".join(f"n{n}p{p:g}" for n, p in sorted(by.items()))
    if settings["restarts"] > 1:
        s += f"-r{settings['restarts']}s{settings['select_at']:g}"
    FSC_SLUG[s] = settings
    return s


def _fsc_cells():
    """``{(env, settings slug, N, m, iterations): n_seeds}``: the main grid, then the extras."""
    cells = {}
    main = _slug(FSC_MAIN)
    for env, spec in FSC_ENVS.items():
        for n in spec["nodes"]:
            for m, its in spec["iterations"].items():
                seeds = spec.get("seeds_by_m", {}).get(int(m), spec.get("seeds", FSC["seeds"]))
                cells[(env, main, n, int(m), its)] = seeds
    for group in FSC.get("extra", []):
        if group["env"] not in FSC_ENVS:
            continue
        for variant in group["variants"]:
            # A variant that sets its own prior also drops the main grid's per-N priors.
            slug = _slug({**FSC_MAIN, **variant, **({"prior_by_nodes": {}} if "prior" in variant else {})})
            for n in group["nodes"]:
                key = (group["env"], slug, n, group["m"], group["iterations"])
                cells[key] = max(cells.get(key, 0), group["seeds"])
    return cells


FSC_CELLS = _fsc_cells()
FSC_MAIN_SLUG = _slug(FSC_MAIN)
FSC_GRADIENT = sorted({(env, n) for env, spec in FSC_ENVS.items() for n in spec["nodes"]})


def _fsc_setting(key):
    """Snakemake params function: ``key`` of the cell's settings (``-`` for no annealing);
    the prior of the main grid's settings may be given per N (``prior_by_nodes``)."""

    def get(w):
        settings = FSC_SLUG[w.init]
        v = settings[key]
        if key == "prior" and settings.get("prior_by_nodes"):
            v = settings["prior_by_nodes"].get(int(w.n), v)
        return "-" if v is None else v

    return get


def _fsc_seeds(w):
    n = FSC_CELLS[(w.fenv, w.init, int(w.n), int(w.m), int(w.it))]
    return f"0-{n - 1}"


def _fsc_gradient_setting(w, key, default=None):
    """gradient.<key>, or gradient.by_nodes.<N>.<key> when given (large N costs more per step);
    ``default`` for an optional key that neither gives."""
    by = FSC["gradient"].get("by_nodes", {}).get(int(w.n), {})
    top = FSC["gradient"][key] if default is None else FSC["gradient"].get(key, default)
    return by.get(key, top)
