# The built-in experiments at a small size plus a POMDP read from a .pomdp file.
#   snakemake --cores 2 --configfile config/examples/with_tiger.yaml
# Outputs: results/with_tiger/ and figures/with_tiger/ (never the default ones).
#
# data/tiger.pomdp is written by the workflow (rule builtin_model, from
# saem_repro.models.tiger); point `file:` at any other .pomdp file to run your own
# problem: its rewards are mapped into [0, 1] for the likelihood (eq. 5) and every value
# is reported in the file's own units (results/reference_values.csv has the map).
# Keys not set here come from config/config.yaml.
profile: with_tiger

seeds: [0, 1, 2]

envs:
  chain:
    delta: gamma
    iterations: 300
    ms: [10, 50, 100]
  hallway:
    delta: 0.99
    iterations: 50
    ms: [100, 1000]
  tiger:
    file: data/tiger.pomdp
    # delta omitted: the default, 0.99 for a POMDP with gamma < 0.99 (Tiger: 0.95)
    iterations: 100
    ms: [10, 100]

figures:
  fig1_m: 50
  fig2_m_thick: 1000
  fig2_m_runs: 100
  curve_seeds: [0, 1, 2]

theorem1:
  deltas:
    chain: [0.995]
    hallway: [0.99]
  n_random: 1
  n_mc: 100000
  rel_halfwidth: 0.05
  learned_m: 100

reference:
  restarts: 10
  det_starts: 5
  seed: 0
