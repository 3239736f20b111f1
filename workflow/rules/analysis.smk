# Analyses behind design choices; not part of the default target.
# Run with: snakemake --cores 2 schedule_sweep


rule schedule_sweep:
    """Step-size sweep (alpha_k schedules x m x 5 seeds) behind the default schedule."""
    conda:
        "../envs/saem-repro.yaml"
    output:
        csv="results/schedule_sweep.csv",
        md="results/schedule_sweep.md",
    params:
        out=lambda w, output: output.csv.removesuffix(".csv"),
    log:
        "logs/schedule_sweep.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    shell:
        "NUMBA_NUM_THREADS={threads} python workflow/scripts/schedule_sweep.py"
        " --out {params.out} > {log} 2>&1"
