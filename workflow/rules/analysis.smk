# Analyses behind design choices; not part of the default target.
# Run with: snakemake --cores 2 schedule_sweep


rule schedule_sweep:
    """Step-size sweep (alpha_k schedules x m x 20 seeds, with the alpha = 1 ablation)
    behind the default schedule; CPU-heavy (about 10 CPU minutes), hence one thread."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        references=f"{RESULTS}/reference_values.csv",
    output:
        csv=f"{RESULTS}/schedule_sweep.csv",
        zeros=f"{RESULTS}/schedule_sweep_zeros.csv",
        md=f"{RESULTS}/schedule_sweep.md",
    params:
        out=lambda w, output: output.csv.removesuffix(".csv"),
    log:
        f"{LOGS}/schedule_sweep.log",
    threads: res("schedule_sweep", 2000, 60)["threads"]
    resources:
        mem_mb=res("schedule_sweep", 2000, 60)["mem_mb"],
        runtime=res("schedule_sweep", 2000, 60)["runtime"],
    shell:
        "NUMBA_NUM_THREADS={threads} python workflow/scripts/schedule_sweep.py"
        " --references {input.references} --out {params.out} > {log} 2>&1"
