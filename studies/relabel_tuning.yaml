# Appendix D as an Optuna search: the relabel proportion p (the true goal panorama replaced by
# a generated one) scored as the paper scores it, by the controller's final one-step success
# with generated goals on its 50 sampled one-step tasks, averaged over 3 training seeds a
# trial. The default sampler is a grid over the paper's four values (0, 0.25, 0.5, 1) with no
# pruner, so that all four are compared at the end as in Appendix D; the `quick-tpe` profile
# searches p in [0, 1] with seeded TPE and the median pruner instead.
# `roughnav tune relabel_tuning`; `roughnav study run relabel_tuning` runs the same training
# units (seeds 0-2) and evaluates them.
study:
  name: relabel_tuning
  title: "Relabel proportion, tuned"
  paper: {section: "Appendix D", figure: "relabel proportion"}
  claims: [relabel-50]
  env: discrete
  # The paper's corridor mazes for training, the CVAE's data and evaluation.
  maze_style: paper
  groups:
    - {name: seen-13, train: ["13:0"], evaluate: ["13:0"]}
  methods:
    - {name: our-oracle}
  components:
    cvae: {config: default, changes: {epochs: 4}}
    controller: {config: quick}
  seeds: [0, 1, 2]
  evaluation: {distances: [1, 5, 10], n_tasks: 50, budget: 100}
  tune:
    method: our-oracle
    space:
      controller.relabel_proportion: {type: categorical, choices: [0.0, 0.25, 0.5, 1.0]}
    objective: {kind: one_step_success}
    direction: maximize
    n_trials: 4
    seeds_per_trial: 3
    sampler: {kind: grid, seed: 0}
    pruner: {kind: none}
default_profile: quick
profiles:
  smoke:
    groups: [{name: seen-7, train: ["7:0"], evaluate: ["7:0"]}]
    components:
      cvae: {config: default, changes: {epochs: 1}}
      controller: {config: quick, changes: {total_steps: 300, learning_starts: 100, eval_every: 150, eval_tasks: 20}}
    cvae_data: {views: 1600, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
    seeds: [0, 1]
    evaluation: {distances: [1, 3], n_tasks: 5, budget: 30}
    tune: {seeds_per_trial: 2}
  quick: {}
  quick-tpe:
    tune:
      space:
        controller.relabel_proportion: {type: float, low: 0.0, high: 1.0}
      n_trials: 8
      sampler: {kind: tpe, seed: 0}
      pruner: {kind: median, n_startup_trials: 3, n_warmup_steps: 1000}
  paper:
    navigator: paper  # as the text says: delete at the first failure, fresh map per task
    components:
      cvae: {config: paper}
      controller: {config: paper}
    seeds: [0, 1, 2, 3, 4]
    evaluation: {distances: [1, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50]}
    tune: {seeds_per_trial: 5}
