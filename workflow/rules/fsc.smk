# Finite-state controllers: snakemake --cores 2 fsc
# Settings: the `fsc:` section of the configuration (read in fsc_common.smk); outputs under
# the profile's results and figures folders.


include: "fsc_common.smk"


rule fsc_warm_jit:
    """Compile the FSC kernels into Numba's on-disk cache once, before the runs fan out
    (after the memoryless kernels of warm_jit, which the FSC sampler shares)."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        "results/jit/compile.tsv",
    output:
        "results/jit/fsc_compile.tsv",
    log:
        "logs/jit/fsc_warm_jit.log",
    shell:
        "python -m saem_repro warm-jit --kinds fsc --out {output} > {log} 2>&1"


rule fsc_runs:
    """SAEM-FSC runs of one (env, init, N, m) cell, all seeds (one process: one JIT load)."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        jit="results/jit/fsc_compile.tsv",
    output:
        f"{RESULTS}/fsc/runs/{{fenv}}/{{init}}/N{{n}}/m{{m}}_k{{it}}.parquet",
    log:
        f"{LOGS}/fsc/runs/{{fenv}}/{{init}}/N{{n}}/m{{m}}_k{{it}}.log",
    benchmark:
        f"{LOGS}/benchmarks/fsc/runs/{{fenv}}/{{init}}/N{{n}}/m{{m}}_k{{it}}.tsv"
    wildcard_constraints:
        n=r"\d+",
        m=r"\d+",
        it=r"\d+",
    params:
        source=lambda w: FSC_ENVS[w.fenv]["source"],
        init=_fsc_setting("init"),
        prior=_fsc_setting("prior"),
        prior_until=_fsc_setting("prior_until"),
        restarts=_fsc_setting("restarts"),
        select_at=_fsc_setting("select_at"),
        seeds=_fsc_seeds,
        schedule=FSC_SCHEDULE,
        delta=FSC["delta"],
        checkpoints=FSC.get("checkpoints", 25),
    threads: 1
    shell:
        "NUMBA_NUM_THREADS={threads} python -m saem_repro.cli.fsc runs"
        " --env {params.source} --label {wildcards.fenv} --nodes {wildcards.n} --m {wildcards.m}"
        " --seeds {params.seeds} --iterations {wildcards.it} --schedule '{params.schedule}'"
        " --delta {params.delta} --init '{params.init}' --checkpoints {params.checkpoints}"
        " --prior {params.prior} --prior-until {params.prior_until} --restarts {params.restarts}"
        " --select-at {params.select_at}"
        " --out {output} > {log} 2>&1"


rule fsc_gradient:
    """Exact-gradient ascent (model-based reference line) for one (env, N)."""
    conda:
        "../envs/saem-repro.yaml"
    output:
        f"{RESULTS}/fsc/gradient/{{fenv}}/N{{n}}.csv",
    log:
        f"{LOGS}/fsc/gradient/{{fenv}}/N{{n}}.log",
    benchmark:
        f"{LOGS}/benchmarks/fsc/gradient/{{fenv}}/N{{n}}.tsv"
    wildcard_constraints:
        n=r"\d+",
    params:
        source=lambda w: FSC_ENVS[w.fenv]["source"],
        restarts=lambda w: _fsc_gradient_setting(w, "restarts"),
        steps=lambda w: _fsc_gradient_setting(w, "steps"),
        lr=FSC["gradient"]["lr"],
        polish=lambda w: _fsc_gradient_setting(w, "polish_steps", 0),
    threads: 1
    shell:
        "OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python -m saem_repro.cli.fsc gradient"
        " --env {params.source} --label {wildcards.fenv} --nodes {wildcards.n} --restarts {params.restarts}"
        " --steps {params.steps} --lr {params.lr} --polish-steps {params.polish} --out {output} > {log} 2>&1"


rule fsc:
    """Table, summary and figure of the FSC experiments."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        runs=[f"{RESULTS}/fsc/runs/{e}/{i}/N{n}/m{m}_k{k}.parquet" for e, i, n, m, k in sorted(FSC_CELLS)],
        gradient=[f"{RESULTS}/fsc/gradient/{e}/N{n}.csv" for e, n in FSC_GRADIENT],
        main=[
            f"{RESULTS}/fsc/runs/{e}/{i}/N{n}/m{m}_k{k}.parquet"
            for e, i, n, m, k in sorted(FSC_CELLS)
            if i == FSC_MAIN_SLUG and k == FSC_ENVS[e]["iterations"].get(m)
        ],
    output:
        csv=f"{RESULTS}/fsc.csv",
        md=f"{RESULTS}/fsc.md",
        figures=expand(f"{FIGDIR}/fsc_{{fenv}}.{{ext}}", fenv=list(FSC_ENVS), ext=("pdf", "png")),
    log:
        f"{LOGS}/fsc/report.log",
    params:
        figure=lambda w, output: os.path.join(os.path.dirname(output.figures[0]), "fsc"),
        # The deep-RL anchors (snakemake deep, an optional extra) when their table exists.
        deep=lambda w: f"--deep {RESULTS}/deep.csv" if os.path.isfile(f"{RESULTS}/deep.csv") else "",
    shell:
        "python -m saem_repro.cli.fsc report --runs {input.runs}"
        " --gradient {input.gradient} --csv {output.csv} --md {output.md} --figure {params.figure}"
        " --figure-runs {input.main} {params.deep} > {log} 2>&1"
