# Which navigator: the paper's as written against the authors' code, each with
# landmarks decoded at z = 0 or with z sampled per view, on unseen paper-style 13x13 mazes
# (one controller and CVAE shared by all four; only the evaluation differs). Not a figure of
# the paper: the measurement behind the quick profiles' choice of the authors' navigator.
study:
  name: navigators
  title: "Navigators: the paper's text against the authors' code (unseen 13x13)"
  paper: {section: "4.3", figure: "Algorithm 1"}
  claims: [unseen-short]
  env: discrete
  maze_style: paper
  groups:
    - {name: unseen-13, train: ["13:0"], evaluate: ["13:1-9"]}
  methods:
    - {name: nav-paper, method: our-oracle, options: {navigator: paper}}
    - {name: nav-authors, method: our-oracle, options: {navigator: authors}}
    - {name: nav-authors-z0, method: our-oracle, options: {navigator: authors, landmark_z: zero}}
    - {name: nav-paper-z0, method: our-oracle, options: {navigator: paper, landmark_z: zero}}
    - {name: nav-authors-explore, method: our-oracle, options: {navigator: authors, landmark_z: zero, retry_epsilon: 0.3}}
    # BEYOND THE PAPER: z = 0 on an edge's first attempt (the surest image), a fresh z on each retry.
    - {name: nav-authors-zero-first, method: our-oracle, options: {navigator: authors, landmark_z: zero-first}}
    # The authors' counting with a fresh map per task: do the deletions kept for a block cost routes?
    - {name: nav-authors-fresh, method: our-oracle, options: {navigator: authors, persist_deletions: false}}
    - {name: random}
  components:
    cvae: {config: default, changes: {epochs: 4}}
    controller: {config: quick}
  seeds: [0]
  evaluation: {distances: [1, 2, 3, 5, 10, 15], n_tasks: 50, budget: 100}
default_profile: quick
profiles:
  smoke:
    groups: [{name: unseen-7, train: ["7:0"], evaluate: ["7:1-2"]}]
    components:
      cvae: {config: default, changes: {epochs: 1}}
      controller: {config: quick, changes: {total_steps: 300, learning_starts: 100, eval_every: 300}}
    cvae_data: {views: 1600, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
    evaluation: {distances: [1, 3], n_tasks: 5, budget: 30}
  quick: {}
  paper:
    groups: [{name: unseen-13, train: ["13:0"], evaluate: ["13:1-19"]}]
    components:
      cvae: {config: paper}
      controller: {config: paper}
    seeds: [0, 1, 2, 3, 4]
    evaluation: {distances: [1, 2, 3, 5, 10, 15, 20, 25, 30]}
