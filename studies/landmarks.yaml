# Which landmarks, BEYOND THE PAPER: the improved profiles' goal images, decoded by
# the CVAE (the method: z sampled per view; or at z = 0, lm-cvae-z0) or retrieved (the true view of another maze's cell whose 5x5 rough-map
# window matches best, drawn with temperature 2; roughnav.planning.retrieval), with one
# controller and CVAE shared by both (the improved profiles' components: five training mazes,
# goals 1..3 tiles away, hindsight, a noisy relabel pool, a noise-augmented CVAE). Evaluated
# in the training maze 15:0 (as imprecise_map) and in five unseen 17x17 mazes (as
# larger_mazes), each with the exact map and with 10% flips. Both methods carry the
# imprecise_map improved navigator options (believed walls as a fallback route, a fresh map
# per task). Not a figure of the paper: the measurement behind the improved profiles' choice
# of retrieval, which was made in the per-face world (docs/findings.md).
study:
  name: landmarks
  title: "Landmarks: decoded by the CVAE against retrieved (beyond the paper)"
  paper: {section: "4.2", figure: "Figure 2"}
  claims: [imprecise-10]
  env: discrete
  maze_style: paper
  navigator: authors
  groups:
    - {name: seen-15, train: ["15:0-4"], evaluate: ["15:0"]}
    - {name: test-17, train: ["15:0-4"], evaluate: ["17:0-4"]}
  noise:
    - {proportion: 0.0}
    - {proportion: 0.1, kind: flip}
  methods:
    - name: lm-retrieval
      method: our-oracle
      options:
        landmarks: retrieval
        retrieval_radius: 2
        retrieval_temperature: 2.0
        wall_cost: 1000
        persist_deletions: false
    - name: lm-cvae
      method: our-oracle
      options: {landmarks: cvae, wall_cost: 1000, persist_deletions: false}
    # Decoded at z = 0 rather than with a z sampled per view (`roughnav probe` crosses more
    # of the seen maze's edges in one step with these than with z-sampled ones).
    - name: lm-cvae-z0
      method: our-oracle
      options: {landmarks: cvae, landmark_z: zero, wall_cost: 1000, persist_deletions: false}
  components:
    cvae: {config: default, changes: {epochs: 4, patch_noise: 0.05}}
    controller:
      config: quick
      changes: {total_steps: 6000, goal_distance: 3, hindsight: 0.5, pool_noise: 0.05}
  seeds: [0]
  evaluation: {distances: [1, 5, 10, 15, 20], n_tasks: 30, budget: 100}
default_profile: quick
profiles:
  smoke:
    groups:
      - {name: seen-7, train: ["7:0"], evaluate: ["7:0"]}
      - {name: test-9, train: ["7:0"], evaluate: ["9:0"]}
    components:
      cvae: {config: default, changes: {epochs: 1, patch_noise: 0.05}}
      controller:
        config: quick
        changes: {total_steps: 300, learning_starts: 100, eval_every: 300, goal_distance: 3}
    cvae_data: {views: 1600, mazes: ["5:0-1", "7:0-2"], held_out: ["7:3"]}
    evaluation: {distances: [1, 3], n_tasks: 5, budget: 30}
  quick: {}
  paper:
    navigator: paper
    components:
      cvae: {config: paper, changes: {patch_noise: 0.05}}
      controller: {config: paper, changes: {goal_distance: 3, hindsight: 0.5, pool_noise: 0.05}}
    seeds: [0, 1, 2, 3, 4]
    evaluation: {distances: [1, 5, 10, 15, 20, 25, 30, 35], n_tasks: 50}
