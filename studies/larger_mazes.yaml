# Appendix A, the table "Results of generalization to larger mazes": the controller trained in
# one 15x15 maze, tested on 5 mazes each of sizes 17, 19 and 21 at distances 1..35.
study:
  name: larger_mazes
  title: "Generalisation to larger mazes"
  # The published numbers are claims.yaml's table_larger_mazes; claim larger-mazes judges it.
  paper: {section: "Appendix A", table: "table_larger_mazes"}
  claims: [larger-mazes]
  env: discrete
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
  quick: {}
  paper:
    components:
      cvae: {config: paper}
      controller: {config: paper}
    seeds: [0, 1, 2, 3, 4]
