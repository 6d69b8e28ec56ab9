# Appendix A, the table "Results of generalization to larger mazes": the controller trained in
# one 15x15 maze, tested on 5 mazes each of sizes 17, 19 and 21 at distances 1..35.
study:
  name: larger_mazes
  title: "Generalisation to larger mazes"
  # The published numbers are claims.yaml's table_larger_mazes; claim larger-mazes judges it.
  paper: {section: "Appendix A", table: "table_larger_mazes"}
  claims: [larger-mazes]
  env: discrete
  # The paper's corridor mazes for training, the CVAE's data and evaluation.
  maze_style: paper
  # quick and improved: the authors' navigator (more than 10 failures, kept in a block, z
  # sampled per view); measured on unseen 13x13 it beats the paper's as written (docs/findings.md).
  navigator: authors
  groups:
    - {name: test-17, train: ["15:0"], evaluate: ["17:0-4"]}
    - {name: test-19, train: ["15:0"], evaluate: ["19:0-4"]}
    - {name: test-21, train: ["15:0"], evaluate: ["21:0-4"]}
  methods:
    - {name: our-oracle}
  components:
    cvae: {config: default, changes: {epochs: 4}}
    controller: {config: quick}
  seeds: [0]
  evaluation: {distances: [1, 5, 10, 15, 20, 25, 30, 35], n_tasks: 50, budget: 100}
default_profile: quick
profiles:
  smoke:
    groups: [{name: test-9, train: ["7:0"], evaluate: ["9:0-1"]}]
    components:
      cvae: {config: default, changes: {epochs: 1}}
      controller: {config: quick, changes: {total_steps: 300, learning_starts: 100, eval_every: 300}}
    cvae_data: {views: 1600, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
    evaluation: {distances: [1, 3], n_tasks: 5, budget: 30}
  quick: {seeds: [0, 1, 2]}  # three training seeds
  paper:
    navigator: paper  # as the text says: delete at the first failure, fresh map per task
    components:
      cvae: {config: paper}
      controller: {config: paper}
    seeds: [0, 1, 2, 3, 4]
  # BEYOND THE PAPER (docs/deviations.md): quick plus roughnav's levers, not the paper's method. The
  # CVAE learns from noisy patches (patch_noise 0.05 ~ flip 0.1); the controller trains on
  # five mazes, on goals 1..3 tiles away, with hindsight goals and a noisy relabel pool, for
  # 6,000 steps, three seeds; the navigator is quick's (authors). Landmarks are retrieved, not
  # decoded: the true view of another maze's cell whose 5x5 rough-map window matches best,
  # drawn with temperature 2 (roughnav.planning.retrieval; the CVAE's decoded views were the
  # measured bottleneck: docs/findings.md).
  improved:
    seeds: [0, 1, 2]
    title: "Generalisation to larger mazes (improved: beyond the paper)"
    groups:
      - {name: test-17, train: ["15:0-4"], evaluate: ["17:0-4"]}
      - {name: test-19, train: ["15:0-4"], evaluate: ["19:0-4"]}
      - {name: test-21, train: ["15:0-4"], evaluate: ["21:0-4"]}
    methods:
      - {name: our-oracle, options: {landmarks: retrieval, retrieval_radius: 2, retrieval_temperature: 2.0}}
    components:
      cvae: {config: default, changes: {epochs: 4, patch_noise: 0.05}}
      controller:
        config: quick
        changes: {total_steps: 6000, goal_distance: 3, hindsight: 0.5, pool_noise: 0.05}
