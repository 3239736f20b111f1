# Workflow profile, picked up automatically by `snakemake` (Snakemake >= 8 reads
# profiles/default next to the Snakefile). Keeps `snakemake --cores 2` on its own
# resumable after an interruption: jobs left incomplete by a kill are re-run instead of
# stopping the workflow with an "incomplete files" error.
rerun-incomplete: true
printshellcmds: false
show-failed-logs: true
