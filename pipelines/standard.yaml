# The stage graph every paper study runs. Each stage names the function that runs one of its
# units ("module:function") and the stages whose outputs it consumes.
name: standard
stages:
  - name: collect
    run: roughnav.pipeline.stages:collect
    consumes: []
    description: collect the CVAE's random-policy views (Appendix B)
  - name: train-cvae
    run: roughnav.pipeline.stages:train_cvae
    consumes: [collect]
    description: train the CVAE landmark generator
  - name: train
    run: roughnav.pipeline.stages:train
    consumes: [train-cvae]
    description: train the controllers and the baselines
  - name: evaluate
    run: roughnav.pipeline.stages:evaluate
    consumes: [train, train-cvae]
    description: run every method on the task sets
  - name: report
    run: roughnav.report.study:report_stage
    consumes: [evaluate]
    description: the success-vs-distance figure and table, read back from MLflow
