# A reduced deep-RL configuration for the tests (about a minute; needs the extra .[deep]),
# an overlay of config/config.yaml:
#   snakemake --cores 1 deep --configfile config/test/deep_quick.yaml
# Outputs: results/deep-quick/. Every setting is given, so none comes from config/config.yaml.
profile: deep-quick

deep:
  seeds: 2
  train_horizon: 100
  eval_episodes: 200
  eval_horizon: 150
  envs:
    - {name: hallway, source: hallway}
  runs:
    - {algo: ppo, setting: default, checkpoints: [1000, 3000], params: {n_steps: 512, batch_size: 64, n_epochs: 2}}
    - {algo: recurrent_ppo, setting: default, checkpoints: [256, 512],
       params: {n_steps: 64, batch_size: 64, n_epochs: 2, lstm_hidden_size: 16}}
