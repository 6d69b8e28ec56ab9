# Every stage and method of the harness at tiny scale: what `make demo` runs (a few minutes
# on 2 cores). Its numbers mean nothing; it proves the pipeline end to end.
study:
  name: smoke
  title: "Smoke: every stage and method at tiny scale"
  paper: {section: "5.1", figure: "Figure 3"}
  claims: [seen-random]
  env: discrete
  groups:
    - {name: seen-7, train: ["7:0"], evaluate: ["7:0"]}
  methods:
    - {name: our-oracle}
    - {name: our-pred}
    - {name: her}
    - {name: map-planner, options: {n_landmarks: 20}}
    - {name: random}
  components:
    cvae: {config: default, changes: {epochs: 1}}
    controller:
      config: quick
      changes: {total_steps: 300, learning_starts: 100, eval_every: 150, eval_tasks: 20,
                pool_refresh: 150, batch_size: 32}
    her: {config: smoke}
    map-planner: {config: smoke}
  cvae_data: {views: 800, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
  seeds: [0]
  evaluation: {distances: [1, 3, 5, 8], n_tasks: 10, budget: 30}
default_profile: smoke
profiles:
  smoke: {}
