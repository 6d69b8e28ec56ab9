# Section 5.1, Figure 3: seen mazes. Each method trains in one maze per size and is evaluated
# in that same maze on the paper's task sets.
study:
  name: seen
  title: "Seen mazes"
  paper: {section: "5.1", figure: "Figure 3"}
  claims: [seen-ordering, seen-random, seen-her-greedy, oracle-vs-pred]
  env: discrete
  # The paper's corridor mazes for training, the CVAE's data and evaluation.
  maze_style: paper
  # quick and improved: the authors' navigator (more than 10 failures, kept in a block, z
  # sampled per view); measured on unseen 13x13 it beats the paper's as written (docs/findings.md).
  navigator: authors
  groups:
    - {name: seen-13, train: ["13:0"], evaluate: ["13:0"]}
    - {name: seen-17, train: ["17:0"], evaluate: ["17:0"]}
  methods:
    - {name: our-oracle}
    - {name: our-pred}
    - {name: her}
    - {name: her-eps, method: her, options: {epsilon: 0.1}}
    - {name: map-planner}
    - {name: random}
  components:
    cvae: {config: default, changes: {epochs: 4}}
    controller: {config: quick}
    her: {config: quick}
    map-planner: {config: quick}
  seeds: [0]
  evaluation: {distances: [1, 5, 10, 15, 20, 25, 30], n_tasks: 50, budget: 100}
default_profile: quick
profiles:
  smoke:
    groups: [{name: seen-7, train: ["7:0"], evaluate: ["7:0"]}]
    components:
      cvae: {config: default, changes: {epochs: 1}}
      controller: {config: quick, changes: {total_steps: 300, learning_starts: 100, eval_every: 300}}
      her: {config: smoke}
      map-planner: {config: smoke}
    cvae_data: {views: 1600, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
    evaluation: {distances: [1, 3], n_tasks: 5, budget: 30}
  quick: {}
  paper:
    navigator: paper  # as the text says: delete at the first failure, fresh map per task
    groups:
      - {name: seen-13, train: ["13:0"], evaluate: ["13:0"]}
      - {name: seen-15, train: ["15:0"], evaluate: ["15:0"]}
      - {name: seen-17, train: ["17:0"], evaluate: ["17:0"]}
      - {name: seen-19, train: ["19:0"], evaluate: ["19:0"]}
      - {name: seen-21, train: ["21:0"], evaluate: ["21:0"]}
    components:
      cvae: {config: paper}
      controller: {config: paper}
      her: {config: paper}
      map-planner: {config: paper}
    seeds: [0, 1, 2, 3, 4]
    evaluation: {distances: [1, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50], n_tasks: 50, budget: 100}
  # What the authors' code ran where it disagrees with the paper's text (docs/field-notes.md): the CVAE
  # with BatchNorm, lr 1e-3, 10 epochs and KL weight = epoch; the controller with lr 1e-3,
  # batch 64, buffer 20k, hard target updates every 1000 steps, 50k steps.
  authors:
    components:
      cvae: {config: authors}
      controller: {config: authors}
      her: {config: quick}
      map-planner: {config: quick}
  # BEYOND THE PAPER (docs/deviations.md): quick plus roughnav's levers, not the paper's method. The
  # CVAE learns from noisy patches (patch_noise 0.05 ~ flip 0.1); the controller trains on
  # five mazes, on goals 1..3 tiles away, with hindsight goals and a noisy relabel pool, for
  # 6,000 steps, three seeds; the navigator is quick's (authors). Landmarks are retrieved, not
  # decoded: the true view of another maze's cell whose 5x5 rough-map window matches best,
  # drawn with temperature 2 (roughnav.planning.retrieval; the CVAE's decoded views were the
  # measured bottleneck: docs/findings.md). The map is built fresh for each task
  # (persist_deletions: false), as in unseen's improved profile (docs/findings.md).
  improved:
    seeds: [0, 1, 2]
    title: "Seen mazes (improved: beyond the paper)"
    groups:
      - {name: seen-13, train: ["13:0", "13:10-13"], evaluate: ["13:0"]}
      - {name: seen-17, train: ["17:0", "17:10-13"], evaluate: ["17:0"]}
    methods:
      - {name: our-oracle, options: {landmarks: retrieval, retrieval_radius: 2, retrieval_temperature: 2.0, persist_deletions: false}}
      - {name: our-pred, options: {landmarks: retrieval, retrieval_radius: 2, retrieval_temperature: 2.0, persist_deletions: false}}
      # The same controllers with the CVAE's landmarks decoded at z = 0 (`roughnav probe`:
      # the noise-augmented CVAE's z = 0 views are crossed in one step more often than
      # retrieved or z-sampled ones).
      - {name: our-oracle-z0, method: our-oracle, options: {landmarks: cvae, landmark_z: zero, persist_deletions: false}}
      - {name: our-pred-z0, method: our-pred, options: {landmarks: cvae, landmark_z: zero, persist_deletions: false}}
      - {name: her}
      - {name: her-eps, method: her, options: {epsilon: 0.1}}
      - {name: map-planner}
      - {name: random}
    components:
      cvae: {config: default, changes: {epochs: 4, patch_noise: 0.05}}
      controller:
        config: quick
        changes: {total_steps: 6000, goal_distance: 3, hindsight: 0.5, pool_noise: 0.05}
      her: {config: quick}
      map-planner: {config: quick}
