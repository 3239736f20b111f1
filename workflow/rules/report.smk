# Reference values, figures, the Theorem 1 table and the claims summary.


rule reference_values:
    """Chain V*(1) and uniform; for every POMDP the uniform policy, the best deterministic and
    the best stochastic memoryless policy (model-based, saem_repro.planners.memoryless)."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        models=model_files(),
    output:
        f"{RESULTS}/reference_values.csv",
    params:
        envs=" ".join(f"--env {env}={env_source(env)}" for env in ENVS),
        reference=lambda w: json.dumps(config["reference"], sort_keys=True),
    log:
        f"{LOGS}/reference_values.log",
    threads: res("reference_values", 1000, 10)["threads"]
    resources:
        mem_mb=res("reference_values", 1000, 10)["mem_mb"],
        runtime=res("reference_values", 1000, 10)["runtime"],
    shell:
        "python workflow/scripts/reference_values.py {params.envs} --reference-json {params.reference:q}"
        " --out {output} > {log} 2>&1"


rule figures:
    """Fig. 1, Fig. 2 (seeds figures.curve_seeds) and every env's sample-size figure (all seeds)."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        runs=f"{RESULTS}/runs_all.parquet",
        curves=f"{RESULTS}/curves.csv",
        references=f"{RESULTS}/reference_values.csv",
    output:
        # The PNGs go into the Snakemake report (snakemake --report), captioned as in the paper.
        [
            f if f.endswith(".pdf") else report(f, caption=figure_caption(f), category="Figures")
            for f in expand(f"{FIGDIR}/{{fig}}.{{ext}}", fig=FIGURES, ext=("pdf", "png"))
        ],
    params:
        figures=lambda w: json.dumps(config["figures"], sort_keys=True),
        envs=" ".join(ENVS),
        out=lambda w, output: os.path.dirname(output[0]),
    log:
        f"{LOGS}/figures.log",
    threads: res("figures", 2000, 5)["threads"]
    resources:
        mem_mb=res("figures", 2000, 5)["mem_mb"],
        runtime=res("figures", 2000, 5)["runtime"],
    shell:
        "python workflow/scripts/figures.py --runs {input.runs} --curves {input.curves}"
        " --references {input.references} --figures-json {params.figures:q} --envs {params.envs}"
        " --out {params.out} > {log} 2>&1"


rule theorem1_env:
    """Theorem 1 check for one env: exact and Monte Carlo mixture likelihood vs exact value
    (one job per env, so Hallway's long Monte Carlo column runs beside the chain's runs)."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        models=lambda w: [f] if (f := env_file(w.env, ENVS[w.env])) else [],
        policy=f"{RESULTS}/runs/{{env}}/m{config['theorem1']['learned_m']}/seed{SEEDS[0]}.policy.csv",
    output:
        f"{RESULTS}/theorem1/{{env}}.csv",
    params:
        source=lambda w: env_source(w.env),
        cfg=lambda w: CONFIG_JSON,  # a function: no wildcard expansion of its braces
    log:
        f"{LOGS}/theorem1_{{env}}.log",
    threads: res("theorem1_env", 2000, 20)["threads"]
    resources:
        mem_mb=res("theorem1_env", 2000, 20)["mem_mb"],
        runtime=res("theorem1_env", 2000, 20)["runtime"],
    shell:
        "python workflow/scripts/theorem1.py --config-json {params.cfg:q} --env {wildcards.env}"
        " --source {params.source} --policy {input.policy} --out {output} > {log} 2>&1"


rule theorem1:
    """The Theorem 1 table of every configured env (csv, markdown, LaTeX)."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        expand(f"{RESULTS}/theorem1/{{env}}.csv", env=list(config["theorem1"]["deltas"])),
    output:
        csv=report(f"{RESULTS}/theorem1.csv", caption="../report/theorem1.rst", category="Tables"),
        md=f"{RESULTS}/theorem1.md",
        tex=f"{RESULTS}/theorem1.tex",
    log:
        f"{LOGS}/theorem1.log",
    threads: res("theorem1", 1000, 5)["threads"]
    resources:
        mem_mb=res("theorem1", 1000, 5)["mem_mb"],
        runtime=res("theorem1", 1000, 5)["runtime"],
    params:
        cfg=lambda w: CONFIG_JSON,  # a function: no wildcard expansion of its braces
    shell:
        "python workflow/scripts/theorem1_table.py --config-json {params.cfg:q} --rows {input}"
        " --out-csv {output.csv} --out-md {output.md} --out-tex {output.tex} > {log} 2>&1"


rule summary:
    """Each claim of Section 6: criterion fixed in advance, counts, Wilson 95 % interval, verdict."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        runs=f"{RESULTS}/runs_all.parquet",
        final=f"{RESULTS}/final.csv",
        theorem1=f"{RESULTS}/theorem1.csv",
        references=f"{RESULTS}/reference_values.csv",
    output:
        csv=report(f"{RESULTS}/claims.csv", caption="../report/claims.rst", category="Tables"),
        md=f"{RESULTS}/summary.md",
    params:
        cfg=lambda w: CONFIG_JSON,  # a function: no wildcard expansion of its braces
        profile=PROFILE,
    log:
        f"{LOGS}/summary.log",
    threads: res("summary", 2000, 5)["threads"]
    resources:
        mem_mb=res("summary", 2000, 5)["mem_mb"],
        runtime=res("summary", 2000, 5)["runtime"],
    shell:
        "python workflow/scripts/summary.py --config-json {params.cfg:q} --runs {input.runs}"
        " --final {input.final} --theorem1 {input.theorem1} --references {input.references}"
        " --profile {params.profile} --out-csv {output.csv} --out-md {output.md} > {log} 2>&1"


rule provenance:
    """The provenance record behind every table and figure (code, software, configuration
    hash, seeds, model hashes) and the resolved configuration, as one JSON file."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        runs=f"{RESULTS}/runs_all.parquet",
    output:
        report(f"{RESULTS}/provenance.json", caption="../report/provenance.rst", category="Provenance"),
    log:
        f"{LOGS}/provenance.log",
    threads: res("provenance", 500, 5)["threads"]
    resources:
        mem_mb=res("provenance", 500, 5)["mem_mb"],
        runtime=res("provenance", 500, 5)["runtime"],
    params:
        cfg=lambda w: CONFIG_JSON,  # a function: no wildcard expansion of its braces
    shell:
        "python workflow/scripts/provenance.py --config-json {params.cfg:q} --runs {input.runs}"
        " --out {output} > {log} 2>&1"
