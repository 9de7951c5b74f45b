# The run configs' presets (vt_drake/run_config.py load_presets): each names the settings it changes from
# its dataclass's defaults (docs/reference-generated.md; a nested config's from that config's defaults);
# YAML anchors share settings between families.

representation:  # learning.train.TrainConfig (vt-train-repr --preset)
  # A few minutes on this 2-core CPU (the smoke test uses max_batches to be shorter still).
  quick: &representation_quick {epochs: 4, batch_size: 32, lr: 0.0005}
  # The quick settings for 10 epochs: what meets the issue's targets on 12k states in about 35 min here.
  cpu: &representation_cpu {epochs: 10, batch_size: 32, lr: 0.0005}
  # The paper's schedule: 100k states, 20 epochs (for a GPU).
  paper: &representation_paper {epochs: 20, batch_size: 64, lr: 0.0001}

policy:  # rl.trpo.TrpoConfig (vt-train-policy --preset)
  # The paper's budget at sb3-contrib's defaults: 1200 episodes of 500 steps, the paper's reward.
  paper: &policy_paper {}
  # The shipped policies' settings before the stop (docs/policy.md): the paper's 1200 episodes, of 100
  # steps, RL-zoo style hyperparameters, the height-shaped alignment reward; evaluated every 50 episodes.
  zoo: &policy_zoo
    max_steps: 100
    height_gain: 10.0
    eval_every: 50
    n_steps: 1024
    n_critic_updates: 20
    log_std_init: -0.5
    normalize: true
    envs: 2
  # Fits a test: 40 episodes of 100 steps.
  small: &policy_small {episodes: 40, max_steps: 100, eval_every: 10, eval_trials: 3, n_steps: 512}

ablation:  # experiments.ablation.AblationConfig (vt-ablation --preset)
  paper: {representation: *representation_paper, policy: *policy_paper}
  # The shipped results' settings: representations as the shipped one (cpu preset), policies the zoo preset.
  cpu:
    representation: *representation_cpu
    policy: {<<: *policy_zoo, observation: representation_located}
    locator: models/pretrained/square-full/representation.pt
  # Under the protective stop (the force-limit issue): every row the shipped Full policy's recipe (cloned
  # from the heuristic with DAgger, on the 1 mm hole, one env; docs/policy.md) with the cpu rows'
  # representations, held out on the ablation's 50 seeds at 2 mm (the square scenario) and 1 mm (one set
  # a cell: a row without vision fails every episode at its full 500 steps, 25 min of a core per 50).
  safety:
    out: results/safety/ablation
    modalities: [full, no_vision, no_haptics, no_vision_no_haptics, locator, state]
    representation: *representation_cpu
    policy:
      <<: *policy_zoo
      scenario: square_1mm
      envs: 1
      observation: representation_located
      action_map: mixed
      demonstrations: 50
      dagger: 5
      dagger_stochastic: true
      heuristic: {label_aligned: 0.002}
      log_std_init: -3.0
      reward: {speed_penalty: 50.0, force_penalty: 0.05, force_threshold: 20.0, stop_reward: -10.0}
      episodes: 0
    representations:
      full: models/pretrained/square-full/representation.pt
      no_vision: results/ablation/cpu/no_vision/representation/located.pt
      no_haptics: results/ablation/cpu/no_haptics/representation/located.pt
      no_vision_no_haptics: results/ablation/cpu/no_vision_no_haptics/representation/located.pt
    locator: models/pretrained/square-full/representation.pt
    seeds:
      full: [0, 1, 2]
      no_vision: [0, 1]
      no_haptics: [0, 1, 2]
      no_vision_no_haptics: [0, 1]
      locator: [0, 1]
      state: [0, 1]
    clearances: [0.001]
    evaluation_scenario: square
  small: {representation: *representation_quick, policy: *policy_small, evaluation_episodes: 20}

transfer:  # experiments.transfer.TransferConfig (vt-transfer --preset): the ablation's cpu settings for every training
  cpu: {}
  small: {evaluation_episodes: 20}
