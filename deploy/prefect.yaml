# rigor deployments: `prefect --no-prompt deploy --all --prefect-file deploy/prefect.yaml` from the repo root
# (docs/deployment.md). Needs PREFECT_API_URL (a dedicated server) and the work pools below:
#   prefect work-pool create rigor-cpu --type process
#   prefect work-pool create rigor-gpu --type process      # workers on GPU machines
# RIGOR_SRC (at deploy time) = where workers find this checkout; /opt/rigor in the Docker image.
name: rigor
prefect-version: 3.9.4

build: null
push: null
pull:
  - prefect.deployments.steps.set_working_directory:
      directory: "{{ $RIGOR_SRC }}"

definitions:
  env_cpu: &env_cpu
    OMP_NUM_THREADS: "2"
    CUDA_VISIBLE_DEVICES: ""
    PREFECT_LOGGING_EXTRA_LOGGERS: rigor
  env_gpu: &env_gpu
    OMP_NUM_THREADS: "4"
    PREFECT_LOGGING_EXTRA_LOGGERS: rigor
  cpu_pool: &cpu_pool
    name: rigor-cpu
    job_variables: {env: *env_cpu}
  gpu_pool: &gpu_pool
    name: rigor-gpu
    job_variables: {env: *env_gpu}

deployments:
  - name: reconstruct-sequence
    description: One capture -> trajectory + dense cloud (predictor on a GPU worker).
    entrypoint: flows/reconstruct.py:reconstruct_sequence
    tags: [rigor, gpu]
    parameters: {capture: /data/drop/example, out: /data/runs/example, config: {}, store: /data/store}
    work_pool: *gpu_pool
    concurrency_limit: 2

  - name: reconstruct-sequence-cpu
    description: Same flow on CPU workers (simulated predictor, synthetic captures, small runs).
    entrypoint: flows/reconstruct.py:reconstruct_sequence
    tags: [rigor, cpu]
    parameters: {capture: /data/drop/example, out: /data/runs/example, config: {}, store: /data/store}
    work_pool: *cpu_pool

  - name: reconstruct-batch
    description: Every capture of a manifest (one reconstruct_sequence per entry).
    entrypoint: flows/reconstruct.py:reconstruct_batch
    tags: [rigor, gpu]
    parameters: {manifest: /data/batches/batch.yaml}
    work_pool: *gpu_pool

  - name: watch-drop-folder
    description: Reconstruct each new capture dropped into /data/drop, once; failed ones retried next scan.
    entrypoint: flows/watch.py:watch_drop_folder
    tags: [rigor, schedule]
    parameters: {drop: /data/drop, out_root: /data/runs, config: {}, store: /data/store, settle_s: 60}
    schedules:
      - cron: "*/15 * * * *"
        timezone: UTC
        active: true
    work_pool: *gpu_pool
    concurrency_limit: 1
