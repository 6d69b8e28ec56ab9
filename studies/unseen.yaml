# Section 5.2, Figure 4: train in one maze, evaluate on the other 19 mazes of its size. Map
# Planner's landmark buffer is seeded with 50 true states of each new maze.
study:
  name: unseen
  title: "Unseen mazes"
  paper: {section: "5.2", figure: "Figure 4"}
  claims: [unseen-short, unseen-mapplanner]
  env: discrete
  groups:
    - {name: unseen-13, train: ["13:0"], evaluate: ["13:1-9"]}
  methods:
    - {name: our-oracle}
    - {name: her}
    - {name: map-planner, options: {seed_states: 50}}
    - {name: random}
  components:
    cvae: {config: default, changes: {epochs: 4}}
    controller: {config: quick}
    her: {config: quick}
    map-planner: {config: quick}
  seeds: [0]
  evaluation: {distances: [1, 2, 3, 5, 10, 15, 20], n_tasks: 50, budget: 100}
default_profile: quick
profiles:
  smoke:
    groups: [{name: unseen-7, train: ["7:0"], evaluate: ["7:1-2"]}]
    components:
      cvae: {config: default, changes: {epochs: 1}}
      controller: {config: quick, changes: {total_steps: 300, learning_starts: 100, eval_every: 300}}
      her: {config: smoke}
      map-planner: {config: smoke}
    cvae_data: {views: 1600, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
    evaluation: {distances: [1, 3], n_tasks: 5, budget: 30}
  quick: {}
  paper:
    groups:
      - {name: unseen-13, train: ["13:0"], evaluate: ["13:1-19"]}
      - {name: unseen-15, train: ["15:0"], evaluate: ["15:1-19"]}
      - {name: unseen-17, train: ["17:0"], evaluate: ["17:1-19"]}
      - {name: unseen-19, train: ["19:0"], evaluate: ["19:1-19"]}
      - {name: unseen-21, train: ["21:0"], evaluate: ["21:1-19"]}
    components:
      cvae: {config: paper}
      controller: {config: paper}
      her: {config: paper}
      map-planner: {config: paper}
    seeds: [0, 1, 2, 3, 4]
    evaluation: {distances: [1, 2, 3, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50]}
