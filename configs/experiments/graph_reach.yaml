# Graph Reach, the paper's pedagogical task: Table I's six models x 3 seeds, and Fig. 4's paths.
#   python scripts/run_experiment.py --config configs/experiments/graph_reach.yaml
name: graph_reach
dataset: data/graph_reach.hdf5        # scripts/collect_demos.py --task graph_reach (250 demos)
obs: low_dim
algos: [iris, iris_no_q, iris_no_goal_vae, bc, bc_rnn, bcq]
seeds: [0, 1, 2]
subsets: [train]                      # data.filter_key per run: train, best_10, best_50, or all
train_config: [configs/iris/graph_reach.yaml]   # over configs/iris/base.yaml and <algo>.yaml
train_overrides: []                   # key=value for every run, e.g. train.max_steps=4000
eval_every: 0                         # > 0: training-time evaluations (train_eval, seeds 5000+i) every so many steps
select: final                         # the protocol's one rule for every row (docs/results.md): the last checkpoint is tested
train_eval: {episodes: 10, num_envs: 10, workers: 0, horizon: 10000}   # seeds 5000+i, disjoint from the test's
final_eval: {episodes: 100, num_envs: 25, workers: 1, horizon: 10000}   # the best checkpoint, 100 fixed instances (seeds 1000+i)
