# Section 5.3 and Appendix E: 15x15 seen mazes with imprecise rough maps. Flip proportions
# 0.1..0.5 (each sampled cell flipped with probability 0.5 by the 'flip' kind), and the three
# scenarios wall->corridor, corridor->wall and mixed at small proportions.
study:
  name: imprecise_map
  title: "Imprecise rough maps"
  paper: {section: "5.3", figure: "Figure 5"}
  claims: [imprecise-10, imprecise-scenarios]
  env: discrete
  # The paper's corridor mazes for training, the CVAE's data and evaluation.
  maze_style: paper
  # quick and improved: the authors' navigator (more than 10 failures, kept in a block, z
  # sampled per view); measured on unseen 13x13 it beats the paper's as written (docs/findings.md).
  navigator: authors
  groups:
    - {name: seen-15, train: ["15:0"], evaluate: ["15:0"]}
  # 10% flips in five realisations of the noise (a unit each, pooled in the report and shown
  # one by one): on this corridor maze the draw decides how many needed corridors a fake wall
  # cuts (docs/findings.md).
  noise:
    - {proportion: 0.1, kind: flip, seed: [0, 1, 2, 3, 4]}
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
  quick: {seeds: [0, 1, 2]}  # three training seeds
  paper:
    navigator: paper  # as the text says: delete at the first failure, fresh map per task
    groups: [{name: seen-15, train: ["15:0"], evaluate: ["15:0"]}]
    noise:
      - {proportion: 0.1, kind: flip, seed: [0, 1, 2, 3, 4]}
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
  # BEYOND THE PAPER (docs/deviations.md): quick plus roughnav's levers, not the paper's method. The
  # CVAE learns from noisy patches (patch_noise 0.05 ~ flip 0.1); the controller trains on
  # five mazes, on goals 1..3 tiles away, with hindsight goals and a noisy relabel pool, for
  # 6,000 steps, three seeds; the navigator is quick's (authors). Landmarks are retrieved, not
  # decoded: the true view of another maze's cell whose 5x5 rough-map window matches best,
  # drawn with temperature 2 (roughnav.planning.retrieval; the CVAE's decoded views were the
  # measured bottleneck: docs/findings.md). The map may try believed walls when its
  # free cells have no route left (wall_cost 1000: a fallback; roughnav.planning.topomap): at
  # flip 0.1 on this maze most of the far tasks have no route on the noisy map. The map is
  # built fresh for each task (persist_deletions: false; the believed walls stand in for the
  # start and goal cells the authors' kept map collects), so one task's false deletions do
  # not cut the next task's route. Both chosen on noise realisations 1 and 2 (docs/findings.md), so of
  # the five 10% flip draws only 0, 3 and 4 are held out for improved.
  improved:
    seeds: [0, 1, 2]
    title: "Imprecise rough maps (improved: beyond the paper)"
    groups:
      - {name: seen-15, train: ["15:0-4"], evaluate: ["15:0"]}
    methods:
      - name: our-oracle
        options:
          landmarks: retrieval
          retrieval_radius: 2
          retrieval_temperature: 2.0
          wall_cost: 1000
          persist_deletions: false
    components:
      cvae: {config: default, changes: {epochs: 4, patch_noise: 0.05}}
      controller:
        config: quick
        changes: {total_steps: 6000, goal_distance: 3, hindsight: 0.5, pool_noise: 0.05}
