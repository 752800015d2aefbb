# Defaults shared by every algorithm; each <algo>.yaml adds its `algo:` section (robomimic's
# defaults, see docs/design.md, unless noted). Override anything: --set train.batch_size=50
train:
  seed: 0
  batch_size: 100
  max_steps: 200000
  precision: auto         # bf16-mixed (bf16 autocast for the MLP/LSTM matmuls) where the CPU has AMX or AVX512-BF16,
                          # else 32-true: elsewhere oneDNN has no bf16 LSTM (iris_common/precision.py); or name one
  num_threads: null       # torch intra-op threads; null: torch's default (every physical core), shared out
                          # among CPU DDP processes. 2 threads trained IRIS 1.32x as fast as 1 on the 2-core
                          # machine (benchmarks/bench_train.py --levers); a thread count changes float rounding
  accelerator: cpu        # Lightning's: cpu, gpu, auto
  devices: 1              # processes (CPUs) or GPUs per machine; > 1 with strategy ddp
  strategy: auto          # ddp: Lightning DDP (gloo on CPU), gradients averaged, batch_size per process
  num_nodes: 1            # machines, for a multi-machine DDP run (docs/design.md)
  ckpt_every: 10000       # periodic checkpoints (and last.ckpt for --resume)
  log_every: 100
  eval_every: 0           # steps between closed-loop evaluations that keep best.ckpt; 0 = off
data:
  obs_keys: null          # low_dim: null = the task's default keys (Graph Reach: agent_pos; robosuite: eef pose, gripper, object-state, or `object` in robomimic's files)
  filter_key: train       # train / valid / best_10 / best_50, or null for every demo
  pad_end: true           # windows start at every step, padded past a demo's end (robomimic's pad_seq_length)
rollout:                  # train.eval_every > 0 (scripts/train_iris.py): the evaluator that scores checkpoints, in this process;
                          # overrides of configs/eval.yaml's selection settings (seeds 5000 + i), any EvalConfig field
  episodes: 20
  horizon: 400
  num_envs: 10            # episodes stepped together (policy calls batched across them)
algo:                     # settings every algorithm reads
  lr_schedule: constant   # robomimic's; cosine: every network's learning rate falls to 0 at train.max_steps
  # speed settings (they change what is learnt by float rounding only)
  fused_adam: true        # one fused Adam kernel per parameter group (false: torch's per-tensor loop)
  # Under bf16-mixed, networks kept in fp32 (per-layer precision): actor, goals, value (online critics
  # and action VAE, batch 100), value_target (batch 100 x target samples). value: bf16 loses on
  # batch-100 MLPs here (benchmarks/bench_train.py --levers); [] = every network in bf16.
  fp32_networks: [value]
