# Default replication of Vlassis & Toussaint (2009), Section 6.
# Validated against config/schema.yaml at start-up. Change m, seeds or iterations here
# (or on the command line: snakemake --cores 2 --config seeds='[0,1,2]').
profile: default

seeds: [0, 1, 2, 3, 4]

envs:
  chain:
    # delta equal to gamma (0.99): the paper's chain setting, constant b(t).
    delta: gamma
    iterations: 1000  # alpha = 1 needs several hundred iterations on the chain (paper_notes.md)
    ms: [10, 50, 100, 1000]
  hallway:
    delta: 0.99
    iterations: 200
    ms: [10, 50, 100, 1000]

saem:
  schedule: "constant:1"
  variant: infinite
  q0: 0.0

figures:
  fig1_m: 50          # Fig. 1: chain, mean ± std over seeds
  fig2_m_thick: 1000  # Fig. 2: thick line with error bars
  fig2_m_runs: 100    # Fig. 2: one dashed line per seed

theorem1:
  deltas:
    chain: [0.991, 0.995, 0.999]
    hallway: [0.96, 0.99, 0.999]
  n_random: 3
  n_mc: 200000
  seed: 2009
  learned_m: 1000     # the learned policy in the table is seed 0's final policy at this m

resources:
  run_mem_mb: 1000
  run_runtime_min: 20
