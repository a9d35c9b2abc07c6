# A submitit SLURM launcher preset for collection shards: one CPU task per shard.
#   braille-collect -m shard=0,1,2,3,4,5,6,7 experiment=paper hydra/launcher=submitit_slurm_cluster
defaults:
  - submitit_slurm
timeout_min: 60
cpus_per_task: 2
tasks_per_node: 1
mem_gb: 8
nodes: 1
partition: null
array_parallelism: 64
