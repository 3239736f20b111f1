# Finite-state controllers (issue 12): snakemake --cores 2 fsc
# Settings: config/fsc.yaml, or the file named by SAEM_REPRO_FSC_CONFIG. They live in their
# own file (own schema) so the replication's config/config.yaml stays as it is.
import os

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
                cells[(env, _slug(FSC["init"]), n, int(m), its)] = FSC["seeds"]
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


rule fsc_warm_jit:
    """Compile the FSC kernels into Numba's on-disk cache once, before the runs fan out."""
    input:
        "results/jit/compile.tsv",
    output:
        "results/jit/fsc_compile.txt",
    shell:
        "python -m saem_repro.analysis.fsc_experiment warm-jit --out {output}"


rule fsc_runs:
    """SAEM-FSC runs of one (env, init, N, m) cell, all seeds (one process: one JIT load)."""
    input:
        jit="results/jit/fsc_compile.txt",
    output:
        "results/fsc/runs/{fenv}/{init}/N{n}/m{m}_k{it}.parquet",
    log:
        "logs/fsc/runs/{fenv}/{init}/N{n}/m{m}_k{it}.log",
    benchmark:
        "logs/benchmarks/fsc/runs/{fenv}/{init}/N{n}/m{m}_k{it}.tsv"
    wildcard_constraints:
        n=r"\d+",
        m=r"\d+",
        it=r"\d+",
    params:
        source=lambda w: FSC_ENVS[w.fenv]["source"],
        init=lambda w: FSC_SLUG[w.init],
        seeds=_fsc_seeds,
        schedule=FSC_SCHEDULE,
        delta=FSC["delta"],
        checkpoints=FSC.get("checkpoints", 25),
    threads: 1
    shell:
        "NUMBA_NUM_THREADS={threads} python -m saem_repro.analysis.fsc_experiment runs"
        " --env {params.source} --label {wildcards.fenv} --nodes {wildcards.n} --m {wildcards.m}"
        " --seeds {params.seeds} --iterations {wildcards.it} --schedule '{params.schedule}'"
        " --delta {params.delta} --init '{params.init}' --checkpoints {params.checkpoints}"
        " --out {output} > {log} 2>&1"


def _fsc_gradient_setting(w, key):
    """gradient.<key>, or gradient.by_nodes.<N>.<key> when given (large N costs more per step)."""
    by = FSC["gradient"].get("by_nodes", {}).get(int(w.n), {})
    return by.get(key, FSC["gradient"][key])


rule fsc_gradient:
    """Exact-gradient ascent (model-based reference line) for one (env, N)."""
    output:
        "results/fsc/gradient/{fenv}/N{n}.csv",
    log:
        "logs/fsc/gradient/{fenv}/N{n}.log",
    benchmark:
        "logs/benchmarks/fsc/gradient/{fenv}/N{n}.tsv"
    wildcard_constraints:
        n=r"\d+",
    params:
        source=lambda w: FSC_ENVS[w.fenv]["source"],
        restarts=lambda w: _fsc_gradient_setting(w, "restarts"),
        steps=lambda w: _fsc_gradient_setting(w, "steps"),
        lr=FSC["gradient"]["lr"],
    threads: 1
    shell:
        "OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python -m saem_repro.analysis.fsc_experiment gradient"
        " --env {params.source} --label {wildcards.fenv} --nodes {wildcards.n} --restarts {params.restarts}"
        " --steps {params.steps} --lr {params.lr} --out {output} > {log} 2>&1"


rule fsc:
    """Table, summary and figure of the FSC experiments."""
    input:
        runs=[f"results/fsc/runs/{e}/{i}/N{n}/m{m}_k{k}.parquet" for e, i, n, m, k in sorted(FSC_CELLS)],
        gradient=[f"results/fsc/gradient/{e}/N{n}.csv" for e, n in FSC_GRADIENT],
    output:
        csv="results/fsc.csv",
        md="results/fsc.md",
        figures=expand("figures/fsc_{fenv}.{ext}", fenv=list(FSC_ENVS), ext=("pdf", "png")),
    log:
        "logs/fsc/report.log",
    params:
        init=FSC["init"],
    shell:
        "python -m saem_repro.analysis.fsc_experiment report --runs {input.runs}"
        " --gradient {input.gradient} --csv {output.csv} --md {output.md} --figure figures/fsc"
        " --init '{params.init}' > {log} 2>&1"
