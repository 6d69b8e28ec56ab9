# dask-jobqueue's configuration for roughnav's GPU workers on SLURM: copy it to
# ~/.config/dask/jobqueue.yaml and edit the account, partition, sizes and paths.
jobqueue:
  slurm:
    name: roughnav-gpu
    cores: 8                    # cores of one job; its unit takes them all as torch threads
    processes: 1                # one Dask worker process a job: one unit at a time
    memory: 64GB
    walltime: "08:00:00"        # a unit cut by the wall time resumes from its last state
    account: my-account
    queue: gpu
    job-extra-directives:
      - "--gres=gpu:1"
    worker-extra-args:
      - "--nthreads"
      - "1"
      - "--resources"
      - "GPU=1"                 # training units under --device cuda ask for it
    job-script-prologue:
      - "source /shared/roughnav/.venv/bin/activate"
      - "export ROUGHNAV_WORKSPACE=/shared/roughnav/workspace"
      - "export ROUGHNAV_CACHE_DIR=/shared/roughnav/cache"
      - "export MLFLOW_TRACKING_URI=http://mlflow-host:5000"
    local-directory: "$TMPDIR"
    log-directory: /shared/roughnav/logs
