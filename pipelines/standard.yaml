# The stage graph every paper study runs. Each stage names the function that runs one of its
# units ("module:function"), the stages whose outputs it consumes, and the roughnav
# subpackages its numbers depend on (`code`): a unit's key hashes their source, so editing a
# subpackage recomputes exactly the stages that declare it (and their consumers).
name: standard
stages:
  - name: collect
    run: roughnav.pipeline.stages.collect:collect
    consumes: []
    code: [maze, roughmap, sim, envs, learned]
    description: collect the CVAE's random-policy views (Appendix B)
  - name: train-cvae
    run: roughnav.pipeline.stages.cvae:train_cvae
    consumes: [collect]
    code: [maze, roughmap, sim, envs, learned]
    description: train the CVAE landmark generator
  - name: train
    run: roughnav.pipeline.stages.train:train
    consumes: [train-cvae]
    code: [maze, roughmap, sim, envs, learned, baselines, planning]
    description: train the controllers and the baselines
  - name: evaluate
    run: roughnav.pipeline.stages.evaluate:evaluate
    consumes: [train, train-cvae]
    code: [maze, roughmap, sim, envs, learned, baselines, planning, evaluation]
    description: run every method on the task sets
  - name: report
    run: roughnav.pipeline.stages.report:report_stage
    consumes: [evaluate]
    code: [evaluation, tracking, report]
    tolerates_failed_inputs: true
    description: the success-vs-distance figure and table, read back from MLflow (failed units listed as missing)
