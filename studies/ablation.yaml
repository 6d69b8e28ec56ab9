# Section 5.4: ablations on 15x15 seen mazes. One controller and one CVAE serve all three:
# the dynamic topological map (the full method), open-loop path following on the 2-D map,
# and the controller alone driven at the goal's panorama.
study:
  name: ablation
  title: "Ablations of the topological map"
  paper: {section: "5.4", figure: "Figure 6"}
  claims: [ablation]
  env: discrete
  # The paper's corridor mazes for training, the CVAE's data and evaluation.
  maze_style: paper
  # quick and improved: the authors' navigator (more than 10 failures, kept in a block, z
  # sampled per view); measured on unseen 13x13 it beats the paper's as written (docs/findings.md).
  navigator: authors
  groups:
    - {name: seen-15, train: ["15:0"], evaluate: ["15:0"]}
  methods:
    - {name: our-dyna-map, method: our-oracle, options: {planner: dynamic}}
    - {name: our-2d-map, method: our-oracle, options: {planner: open-loop}}
    - {name: our-no-map, method: our-oracle, options: {planner: none}}
  components:
    cvae: {config: default, changes: {epochs: 4}}
    controller: {config: quick}
  seeds: [0]
  evaluation: {distances: [1, 5, 10, 15, 20, 25, 30], n_tasks: 50, budget: 100}
default_profile: quick
profiles:
  smoke:
    groups: [{name: seen-7, train: ["7:0"], evaluate: ["7:0"]}]
    components:
      cvae: {config: default, changes: {epochs: 1}}
      controller: {config: quick, changes: {total_steps: 300, learning_starts: 100, eval_every: 300}}
    cvae_data: {views: 1600, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
    evaluation: {distances: [1, 3], n_tasks: 5, budget: 30}
  quick: {seeds: [0, 1, 2, 3, 4]}  # the paper's five training seeds
  # quick with the dynamic map built fresh for each task (persist_deletions: false), the rest
  # as quick: the authors' navigator keeps its deletions across a block's 50 tasks, and in a
  # seen maze with an exact map every deletion is false (docs/findings.md).
  quick-fresh:
    seeds: [0, 1, 2, 3, 4]
    title: "Ablations of the topological map (a fresh map per task)"
    methods:
      - {name: our-dyna-map, method: our-oracle, options: {planner: dynamic, persist_deletions: false}}
      - {name: our-2d-map, method: our-oracle, options: {planner: open-loop}}
      - {name: our-no-map, method: our-oracle, options: {planner: none}}
  paper:
    navigator: paper  # as the text says: delete at the first failure, fresh map per task
    components:
      cvae: {config: paper}
      controller: {config: paper}
    seeds: [0, 1, 2, 3, 4]
    evaluation: {distances: [1, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50]}
  # BEYOND THE PAPER (docs/deviations.md): quick plus roughnav's levers, not the paper's method. The
  # CVAE learns from noisy patches (patch_noise 0.05 ~ flip 0.1); the controller trains on
  # five mazes, on goals 1..3 tiles away, with hindsight goals and a noisy relabel pool, for
  # 6,000 steps, three seeds; the navigator is quick's (authors). Landmarks are retrieved, not
  # decoded: the true view of another maze's cell whose 5x5 rough-map window matches best,
  # drawn with temperature 2 (roughnav.planning.retrieval; the CVAE's decoded views were the
  # measured bottleneck: docs/findings.md). The dynamic map is built fresh for each
  # task (persist_deletions: false): kept, its false deletions leave many of the far tasks
  # without a route, below open-loop following (docs/findings.md).
  improved:
    seeds: [0, 1, 2]
    title: "Ablations of the topological map (improved: beyond the paper)"
    groups:
      - {name: seen-15, train: ["15:0-4"], evaluate: ["15:0"]}
    methods:
      - {name: our-dyna-map, method: our-oracle, options: {planner: dynamic, landmarks: retrieval, retrieval_radius: 2, retrieval_temperature: 2.0, persist_deletions: false}}
      - {name: our-2d-map, method: our-oracle, options: {planner: open-loop, landmarks: retrieval, retrieval_radius: 2, retrieval_temperature: 2.0}}
      - {name: our-no-map, method: our-oracle, options: {planner: none}}
    components:
      cvae: {config: default, changes: {epochs: 4, patch_noise: 0.05}}
      controller:
        config: quick
        changes: {total_steps: 6000, goal_distance: 3, hindsight: 0.5, pool_noise: 0.05}
