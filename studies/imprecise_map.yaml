# Section 5.3 and Appendix E: 15x15 seen mazes with imprecise rough maps. Flip proportions
# 0.1..0.5 (each sampled cell flipped with probability 0.5 by the 'flip' kind), and the three
# scenarios wall->corridor, corridor->wall and mixed at small proportions.
study:
  name: imprecise_map
  title: "Imprecise rough maps"
  paper: {section: "5.3", figure: "Figure 5"}
  claims: [imprecise-10, imprecise-scenarios]
  env: discrete
  groups:
    - {name: seen-15, train: ["15:0"], evaluate: ["15:0"]}
  noise:
    - {proportion: 0.1, kind: flip}
    - {proportion: 0.3, kind: flip}
    - {proportion: 0.5, kind: flip}
    - {proportion: 0.1, kind: wall-to-corridor}
    - {proportion: 0.1, kind: corridor-to-wall}
    - {proportion: 0.1, kind: mixed}
  methods:
    - {name: our-oracle}
  components:
    cvae: {config: default, changes: {epochs: 4}}
    controller: {config: quick}
  seeds: [0]
  evaluation: {distances: [1, 5, 10, 15, 20, 25, 30], n_tasks: 50, budget: 100}
default_profile: quick
profiles:
  smoke:
    groups: [{name: seen-7, train: ["7:0"], evaluate: ["7:0"]}]
    noise: [{proportion: 0.1, kind: flip}, {proportion: 0.1, kind: mixed}]
    components:
      cvae: {config: default, changes: {epochs: 1}}
      controller: {config: quick, changes: {total_steps: 300, learning_starts: 100, eval_every: 300}}
    cvae_data: {views: 1600, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
    evaluation: {distances: [1, 3], n_tasks: 5, budget: 30}
  quick: {}
  paper:
    groups: [{name: seen-15, train: ["15:0"], evaluate: ["15:0"]}]
    noise:
      - {proportion: 0.1, kind: flip}
      - {proportion: 0.2, kind: flip}
      - {proportion: 0.3, kind: flip}
      - {proportion: 0.4, kind: flip}
      - {proportion: 0.5, kind: flip}
      - {proportion: 0.05, kind: wall-to-corridor}
      - {proportion: 0.1, kind: wall-to-corridor}
      - {proportion: 0.05, kind: corridor-to-wall}
      - {proportion: 0.1, kind: corridor-to-wall}
      - {proportion: 0.05, kind: mixed}
      - {proportion: 0.1, kind: mixed}
    components:
      cvae: {config: paper}
      controller: {config: paper}
    seeds: [0, 1, 2, 3, 4]
    evaluation: {distances: [1, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50]}
