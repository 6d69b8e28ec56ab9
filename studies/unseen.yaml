# Section 5.2, Figure 4: train in one maze, evaluate on the other 19 mazes of its size. Map
# Planner's landmark buffer is seeded with 50 true states of each new maze.
study:
  name: unseen
  title: "Unseen mazes"
  paper: {section: "5.2", figure: "Figure 4"}
  claims: [unseen-short, unseen-mapplanner]
  env: discrete
  # The paper's corridor mazes for training, the CVAE's data and evaluation.
  maze_style: paper
  # quick and improved: the authors' navigator (more than 10 failures, kept in a block, z
  # sampled per view); measured on unseen 13x13 it beats the paper's as written (docs/findings.md).
  navigator: authors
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
  quick: {seeds: [0, 1, 2]}
  paper:
    navigator: paper  # as the text says: delete at the first failure, fresh map per task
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
  # BEYOND THE PAPER (docs/deviations.md): quick plus roughnav's levers, not the paper's method. The
  # CVAE learns from noisy patches (patch_noise 0.05 ~ flip 0.1); the controller trains on
  # five mazes, on goals 1..3 tiles away, with hindsight goals and a noisy relabel pool, for
  # 6,000 steps, three seeds; the navigator is quick's (authors). Landmarks are retrieved, not
  # decoded: the true view of another maze's cell whose 5x5 rough-map window matches best,
  # drawn with temperature 2 (roughnav.planning.retrieval; the CVAE's decoded views were the
  # measured bottleneck: docs/findings.md). The map is built fresh for each task
  # (persist_deletions: false): kept, its false deletions leave far tasks without a route
  # (docs/findings.md).
  improved:
    title: "Unseen mazes (improved: beyond the paper)"
    seeds: [0, 1, 2]
    groups:
      - {name: unseen-13, train: ["13:0", "13:10-13"], evaluate: ["13:1-9"]}
    methods:
      - {name: our-oracle, options: {landmarks: retrieval, retrieval_radius: 2, retrieval_temperature: 2.0, persist_deletions: false}}
      # The same controllers with the CVAE's landmarks decoded at z = 0 (docs/findings.md).
      - {name: our-oracle-z0, method: our-oracle, options: {landmarks: cvae, landmark_z: zero, persist_deletions: false}}
      - {name: her}
      - {name: map-planner, options: {seed_states: 50}}
      - {name: random}
    components:
      cvae: {config: default, changes: {epochs: 4, patch_noise: 0.05}}
      controller:
        config: quick
        changes: {total_steps: 6000, goal_distance: 3, hindsight: 0.5, pool_noise: 0.05}
      her: {config: quick}
      map-planner: {config: quick}
