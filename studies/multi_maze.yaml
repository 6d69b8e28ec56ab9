# Appendix A: the controller trained on 5 mazes (alternating every 100 episodes) against one
# maze, both evaluated on unseen mazes of 13x13 and 17x17.
study:
  name: multi_maze
  title: "Multi-maze training"
  paper: {section: "Appendix A", figure: "multi-maze training"}
  claims: [multi-maze]
  env: discrete
  # The paper's corridor mazes for training, the CVAE's data and evaluation.
  maze_style: paper
  groups:
    - {name: one-13, train: ["13:0"], evaluate: ["13:10-14"]}
    - {name: five-13, train: ["13:0-4"], evaluate: ["13:10-14"]}
    - {name: one-17, train: ["17:0"], evaluate: ["17:10-14"]}
    - {name: five-17, train: ["17:0-4"], evaluate: ["17:10-14"]}
  methods:
    - {name: our-oracle, train: {controller: {switch_every: 100}}}
  components:
    cvae: {config: default, changes: {epochs: 4}}
    controller: {config: quick}
  seeds: [0]
  evaluation: {distances: [1, 5, 10, 15, 20, 25, 30, 35], n_tasks: 50, budget: 100}
default_profile: quick
profiles:
  smoke:
    groups:
      - {name: one-7, train: ["7:0"], evaluate: ["7:5"]}
      - {name: five-7, train: ["7:0-4"], evaluate: ["7:5"]}
    components:
      cvae: {config: default, changes: {epochs: 1}}
      controller: {config: quick, changes: {total_steps: 300, learning_starts: 100, eval_every: 300}}
    cvae_data: {views: 1600, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
    evaluation: {distances: [1, 3], n_tasks: 5, budget: 30}
  quick: {}
  paper:
    navigator: paper  # as the text says: delete at the first failure, fresh map per task
    groups:
      - {name: one-13, train: ["13:0"], evaluate: ["13:5-19"]}
      - {name: five-13, train: ["13:0-4"], evaluate: ["13:5-19"]}
      - {name: one-17, train: ["17:0"], evaluate: ["17:5-19"]}
      - {name: five-17, train: ["17:0-4"], evaluate: ["17:5-19"]}
    components:
      cvae: {config: paper}
      controller: {config: paper}
    seeds: [0, 1, 2, 3, 4]
    evaluation: {distances: [1, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50]}
