# Appendix D: the relabel proportion p (the true goal panorama replaced by a generated one).
# The figure of the paper is the one-step success curve during training (logged per unit to
# MLflow as eval/one_step_success); the evaluation below adds navigation success.
study:
  name: relabel
  title: "Relabel proportion"
  paper: {section: "Appendix D", figure: "relabel proportion"}
  claims: [relabel-50]
  env: discrete
  # The paper's corridor mazes for training, the CVAE's data and evaluation.
  maze_style: paper
  groups:
    - {name: seen-13, train: ["13:0"], evaluate: ["13:0"]}
  methods:
    - {name: our-oracle-p0, method: our-oracle, train: {controller: {relabel_proportion: 0.0}}}
    - {name: our-oracle-p25, method: our-oracle, train: {controller: {relabel_proportion: 0.25}}}
    - {name: our-oracle-p50, method: our-oracle, train: {controller: {relabel_proportion: 0.5}}}
    - {name: our-oracle-p100, method: our-oracle, train: {controller: {relabel_proportion: 1.0}}}
  components:
    cvae: {config: default, changes: {epochs: 4}}
    controller: {config: quick}
  seeds: [0]
  evaluation: {distances: [1, 5, 10], n_tasks: 50, budget: 100}
default_profile: quick
profiles:
  smoke:
    groups: [{name: seen-7, train: ["7:0"], evaluate: ["7:0"]}]
    components:
      cvae: {config: default, changes: {epochs: 1}}
      controller: {config: quick, changes: {total_steps: 300, learning_starts: 100, eval_every: 300}}
    cvae_data: {views: 1600, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
    evaluation: {distances: [1, 3], n_tasks: 5, budget: 30}
  quick: {}
  paper:
    navigator: paper  # as the text says: delete at the first failure, fresh map per task
    components:
      cvae: {config: paper}
      controller: {config: paper}
    seeds: [0, 1, 2, 3, 4]
