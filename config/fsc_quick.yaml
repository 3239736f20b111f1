# A reduced FSC configuration for the tests (about a minute).
schedule: "constant:0.7"
delta: 0.99
init: "dirichlet:1"
seeds: 2
checkpoints: 4
envs:
  hallway:
    source: hallway
    nodes: [1, 2]
    iterations: {50: 4, 200: 2}
gradient:
  restarts: 1
  steps: 20
  lr: 0.1
extra:
  - {env: hallway, nodes: [2], m: 50, iterations: 6, seeds: 1,
     variants: [{init: "uniform"}, {init: "split:1"}, {prior: 1.0e-5, prior_until: 0.5}, {restarts: 2}]}
