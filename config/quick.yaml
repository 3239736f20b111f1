# A reduced configuration that runs the whole DAG in well under a minute
# (used by the test suite): snakemake --cores 2 --configfile config/quick.yaml
profile: quick

seeds: [0, 1]

envs:
  chain:
    delta: gamma
    iterations: 15
    ms: [10, 50, 100, 1000]
  hallway:
    delta: 0.99
    iterations: 10
    ms: [10, 50, 100, 1000]

saem:
  schedule: "constant:1"
  variant: infinite
  q0: 0.0

figures:
  fig1_m: 50
  fig2_m_thick: 1000
  fig2_m_runs: 100

theorem1:
  deltas:
    chain: [0.995]
    hallway: [0.99]
  n_random: 1
  n_mc: 20000
  seed: 2009
  learned_m: 1000

resources:
  run_mem_mb: 1000
  run_runtime_min: 5
