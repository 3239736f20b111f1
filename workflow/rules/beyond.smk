# Model-free baselines on SAEM's axes and the paper's statements as ablations.
# Run: snakemake --cores 2 beyond   (configuration: the `beyond:` section of the config)
import json
import os

from snakemake.exceptions import WorkflowError

BEYOND = config.get("beyond", {})
BEYOND_JSON = json.dumps(BEYOND, sort_keys=True)
BEYOND_ENVS = list(BEYOND.get("envs", {}))
BEYOND_ALGOS = list(BEYOND.get("algos", []))
BEYOND_ABL = BEYOND.get("ablations", {})
BEYOND_TERMINAL_ENVS = BEYOND_ABL.get("terminal_envs", [])
BEYOND_EXACT_ENVS = list(BEYOND_ABL.get("exact_em_iterations", {}))

if BEYOND:
    from saem_repro.analysis.beyond import reported_seeds

    try:
        reported_seeds(BEYOND)  # tuning seeds must be disjoint from the reported ones
    except ValueError as exc:
        raise WorkflowError(f"config: {exc}") from None


wildcard_constraints:
    algo="[a-z_]+",
    benv="[a-z]+",


rule beyond_warm_jit:
    """Compile the baselines' kernels, the comparison's SAEM curve and Perseus into Numba's
    on-disk cache once, before the learners, ablations and the solver fan out (after the
    memoryless kernels of warm_jit)."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        "results/jit/compile.tsv",
    output:
        "results/jit/beyond_compile.tsv",
    log:
        "logs/jit/beyond_warm_jit.log",
    shell:
        "python -m saem_repro warm-jit --kinds baselines,perseus --out {output} > {log} 2>&1"


rule beyond_learners:
    """Tune one algorithm on tuning seeds, then run it on the reported seeds."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        jit="results/jit/beyond_compile.tsv",  # profile-independent (beyond_warm_jit)
    output:
        tune=f"{RESULTS}/beyond/tune/{{benv}}/{{algo}}.csv",
        runs=f"{RESULTS}/beyond/runs/{{benv}}/{{algo}}.parquet",
    log:
        f"{LOGS}/beyond/learners/{{benv}}/{{algo}}.log",
    benchmark:
        f"{LOGS}/benchmarks/beyond/learners/{{benv}}/{{algo}}.tsv"
    params:
        cfg=BEYOND_JSON,
    threads: 1
    shell:
        "NUMBA_NUM_THREADS={threads} python workflow/scripts/beyond_learners.py"
        " --env {wildcards.benv} --algo {wildcards.algo} --config-json '{params.cfg}'"
        " --tune-out {output.tune} --runs-out {output.runs} > {log} 2>&1"


rule beyond_ablation:
    """One SAEM ablation (terminal / delta / horizon / exact_em) on one env."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        jit="results/jit/beyond_compile.tsv",  # profile-independent (beyond_warm_jit)
    output:
        runs=f"{RESULTS}/beyond/ablations/{{what}}_{{benv}}.parquet",
        footnote=f"{RESULTS}/beyond/ablations/{{what}}_{{benv}}.footnote.csv",
    wildcard_constraints:
        what="terminal|delta|horizon|exact_em",
    log:
        f"{LOGS}/beyond/ablations/{{what}}_{{benv}}.log",
    benchmark:
        f"{LOGS}/benchmarks/beyond/ablations/{{what}}_{{benv}}.tsv"
    params:
        cfg=BEYOND_JSON,
    threads: 1
    shell:
        "NUMBA_NUM_THREADS={threads} python workflow/scripts/beyond_ablations.py {wildcards.what}"
        " --env {wildcards.benv} --config-json '{params.cfg}' --out {output.runs}"
        " --footnote-out {output.footnote} > {log} 2>&1"


BEYOND_TABLES = ["baselines", "tuning", "terminal", "deltas", "horizons", "exact_em", "footnote"]
BEYOND_FIGURES = ["learners", "ablations"]


rule beyond_solver:
    """Perseus on Hallway (the point-based solver's value: a reference line of the figure)."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        jit="results/jit/beyond_compile.tsv",  # profile-independent (beyond_warm_jit)
    output:
        f"{RESULTS}/solve/hallway/solve.csv",
    log:
        f"{LOGS}/beyond/solver.log",
    benchmark:
        f"{LOGS}/benchmarks/beyond/solver.tsv"
    params:
        seconds=BEYOND.get("solver_seconds", 15),
        episodes=BEYOND.get("solver_episodes", 10000),
        out=lambda w, output: os.path.dirname(output[0]),
    threads: 2
    shell:
        "python -m saem_repro solve --env hallway --seconds {params.seconds} --episodes {params.episodes}"
        " --out {params.out} > {log} 2>&1"


rule beyond_report:
    """Tables, results/beyond.md and the figures of the baselines and ablations."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        learners=expand(f"{RESULTS}/beyond/runs/{{benv}}/{{algo}}.parquet", benv=BEYOND_ENVS, algo=BEYOND_ALGOS),
        tuning=expand(f"{RESULTS}/beyond/tune/{{benv}}/{{algo}}.csv", benv=BEYOND_ENVS, algo=BEYOND_ALGOS),
        terminal=expand(f"{RESULTS}/beyond/ablations/terminal_{{benv}}.parquet", benv=BEYOND_TERMINAL_ENVS),
        delta=f"{RESULTS}/beyond/ablations/delta_hallway.parquet",
        horizon=f"{RESULTS}/beyond/ablations/horizon_chain.parquet",
        exact=expand(f"{RESULTS}/beyond/ablations/exact_em_{{benv}}.parquet", benv=BEYOND_EXACT_ENVS),
        footnote=expand(f"{RESULTS}/beyond/ablations/exact_em_{{benv}}.footnote.csv", benv=BEYOND_EXACT_ENVS),
        # Reference lines: the memoryless optimum and V*, and the point-based solver's value.
        refs=BEYOND.get("reference_values", f"{RESULTS}/reference_values.csv"),
        solver=BEYOND.get("solver", f"{RESULTS}/solve/hallway/solve.csv"),
    output:
        tables=expand(f"{RESULTS}/beyond/{{t}}.csv", t=BEYOND_TABLES),
        md=f"{RESULTS}/beyond.md",
        figures=expand(f"{FIGDIR}/beyond/{{f}}.{{ext}}", f=BEYOND_FIGURES, ext=("pdf", "png")),
    log:
        f"{LOGS}/beyond/report.log",
    benchmark:
        f"{LOGS}/benchmarks/beyond/report.tsv"
    params:
        cfg=BEYOND_JSON,
        results=lambda w, output: output.md.removesuffix(".md"),
        figures=lambda w, output: os.path.dirname(output.figures[0]),
        # The deep-RL anchors (snakemake deep, an optional extra) when their table exists.
        deep=lambda w: f"--deep {RESULTS}/deep.csv" if os.path.isfile(f"{RESULTS}/deep.csv") else "",
    shell:
        "python workflow/scripts/beyond_report.py --config-json '{params.cfg}'"
        " --learners {input.learners} --tuning {input.tuning} --terminal {input.terminal}"
        " --delta {input.delta} --horizon {input.horizon} --exact {input.exact}"
        " --footnote {input.footnote} --results {params.results} --md {output.md}"
        " --figures {params.figures} --reference-values {input.refs} --solver {input.solver} {params.deep} > {log} 2>&1"


rule beyond:
    """Everything of the beyond target (baselines, ablations, report)."""
    input:
        rules.beyond_report.output,
