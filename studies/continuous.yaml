# Section 5.5: acceleration actions. The controller gets several steps per landmark and a
# landmark counts as reached within a radius; HER and Map Planner train on the continuous env.
study:
  name: continuous
  title: "Continuous control"
  paper: {section: "5.5", figure: "Figure 7"}
  claims: [continuous-her]
  env: continuous
  # The paper's corridor mazes for training, the CVAE's data and evaluation.
  maze_style: paper
  # quick: the authors' navigator (more than 3 failures in the continuous env, kept in a
  # block, z sampled per view); paper: the paper's.
  navigator: authors
  groups:
    - {name: seen-13, train: ["13:0"], evaluate: ["13:0"]}
  methods:
    - {name: our-oracle}
    - {name: her}
    - {name: map-planner}
    - {name: random}
  components:
    cvae: {config: default, changes: {epochs: 4}}
    # The continuous config: the paper's learning rate with hindsight goals (beyond the
    # paper; docs/deviations.md).
    controller: {config: continuous}
    her: {config: continuous-quick}
    map-planner: {config: continuous-quick}
  seeds: [0]
  evaluation: {distances: [1, 2, 3, 5, 10], n_tasks: 20, budget: 100}
default_profile: quick
profiles:
  smoke:
    groups: [{name: seen-5, train: ["5:0"], evaluate: ["5:0"]}]
    components:
      cvae: {config: default, changes: {epochs: 1}}
      controller: {config: continuous, changes: {total_steps: 200, learning_starts: 50, eval_every: 200, eval_tasks: 4}}
      her: {config: smoke, changes: {env: continuous}}
      map-planner: {config: smoke, changes: {env: continuous, threshold: 0.3, clip: 15.0}}
    cvae_data: {views: 1600, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
    evaluation: {distances: [1], n_tasks: 2, budget: 20}
  quick: {}
  paper:
    navigator: paper  # as the text says: delete at the first failure, fresh map per task
    components:
      cvae: {config: paper}
      controller: {config: continuous, changes: {total_steps: 1000000}}
      her: {config: continuous-quick, changes: {total_steps: 1000000, buffer_size: 100000}}
      map-planner: {config: continuous-quick, changes: {total_steps: 1000000}}
    seeds: [0, 1, 2, 3, 4]
    # A perfect instrument needs about 5.5 continuous steps a tile (`roughnav evaluate --method
    # scripted --env continuous`): a budget of 100 ends every episode near d = 17,
    # so the paper's distances get 6 steps a tile at d = 50 (the paper names no budget).
    evaluation: {distances: [1, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50], n_tasks: 50, budget: 300}
