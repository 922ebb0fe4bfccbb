// Configuration of the models, PPO and the training run; every key declared once in its
// VisitFields.
#pragma once

#include <vector>

#include "common/config/fields.h"
#include "common/util/status.h"

namespace cotrain {

// One agent's own network widths over the shared model.hidden / model.vf_hidden: the two agents
// solve tasks of different difficulty, and the target, which trains on most rows for most epochs,
// is most of an update's arithmetic (docs/training.md, "Narrower networks"). Empty: the shared
// list.
struct AgentModelConfig {
  std::vector<int> hidden;     // policy MLP hidden sizes; empty: model.hidden
  std::vector<int> vf_hidden;  // value MLP hidden sizes; empty: model.vf_hidden
  // Entries of this agent's observation (0-based, docs/model.md) its policy does not see: their
  // first-layer weights are zero from initialisation on and are never trained, so the policy,
  // and its export, is a function of the other entries only. The critic still sees every entry.
  std::vector<int> policy_ignores;
  // This agent's initial action log-std (with model.learn_log_std false, its fixed exploration
  // std is exp of it) in place of model.init_log_std; kSharedLogStd: the shared value. At most
  // model.log_std_max (ValidatePpoConfig), which stays shared.
  static constexpr double kSharedLogStd = 1e9;
  double init_log_std = kSharedLogStd;
};

template <class V>
void VisitFields(AgentModelConfig& c, V& v) {
  v("hidden", c.hidden, Bounds::Closed(1, 4096),
    "this agent's policy hidden layer sizes, [] = model.hidden");
  v("vf_hidden", c.vf_hidden, Bounds::Closed(1, 4096),
    "this agent's value hidden layer sizes, [] = model.vf_hidden");
  v("policy_ignores", c.policy_ignores, Bounds::Closed(0, 5),
    "observation entries (0-based) this agent's policy does not see, [] = none");
  v("init_log_std", c.init_log_std, Bounds::Closed(-10.0, AgentModelConfig::kSharedLogStd),
    "this agent's initial (fixed: model.learn_log_std false) action log-std, "
    "1e9 = model.init_log_std");
}

struct ModelConfig {
  std::vector<int> hidden = {64, 64};     // policy MLP hidden sizes, tanh
  std::vector<int> vf_hidden = {64, 64};  // value MLP hidden sizes, tanh
  bool free_log_std = false;              // true: state-independent log-std parameter
  bool orthogonal_init = true;
  double init_log_std = 0.0;
  // Upper bound of the action log-std, applied wherever the policy produces it (training, sampling,
  // export). Actions are clipped to [-1, 1] by the env, so beyond std ~1 more noise only turns the
  // policy into a random bang-bang one; the target's log-std was seen to drift there. 1e9 = off.
  // A clamp: above the cap the gradient is zero, so a free log-std that starts above it is never
  // learned (a warning at the start; docs/training.md, "A fixed std").
  double log_std_max = 1e9;
  // The value MLP sees both agents' observations (the observer's 6 entries, then the target's 4),
  // the policy only its own: a centralised critic (as in MAPPO). The target's own observation
  // holds nothing of the track; with the observer's it can tell what its return will be. Only
  // training uses the critic, so the exported policies are unchanged.
  bool central_critic = false;
  // false (needs free_log_std): the action std stays at exp(init_log_std) for the whole run (the
  // log-std's gradient is dropped), a fixed exploration noise. Actions are clipped to [-1, 1] by
  // the environment, so a learned std is pushed up by clipped actions whatever the task
  // (measured: the observer's std sat at model.log_std_max for entire runs).
  bool learn_log_std = true;
  // Per-agent widths (model.observer.*, model.target.*); see AgentModelConfig.
  AgentModelConfig observer;
  AgentModelConfig target;
  // Resolved by WithAgentModel from the agent's policy_ignores (not a key of its own).
  std::vector<int> policy_ignores;
};

// `model` with one agent's non-empty AgentModelConfig lists in place of the shared ones (use
// AgentModel in common/nn/models.h to pick the agent).
inline ModelConfig WithAgentModel(ModelConfig model, const AgentModelConfig& u) {
  if (!u.hidden.empty()) model.hidden = u.hidden;
  if (!u.vf_hidden.empty()) model.vf_hidden = u.vf_hidden;
  model.policy_ignores = u.policy_ignores;
  if (u.init_log_std != AgentModelConfig::kSharedLogStd) model.init_log_std = u.init_log_std;
  return model;
}

template <class V>
void VisitFields(ModelConfig& c, V& v) {
  v("hidden", c.hidden, Bounds::Closed(1, 4096), "policy hidden layer sizes");
  v("vf_hidden", c.vf_hidden, Bounds::Closed(1, 4096), "value hidden layer sizes");
  v("free_log_std", c.free_log_std, Bounds::Any(), "state-independent log-std");
  v("orthogonal_init", c.orthogonal_init, Bounds::Any(), "orthogonal weight initialisation");
  v("init_log_std", c.init_log_std, Bounds::Closed(-10.0, 2.0), "initial action log-std");
  v("log_std_max", c.log_std_max, Bounds::Closed(-10.0, 1e9),
    "cap of the action log-std, 1e9 = off");
  v("central_critic", c.central_critic, Bounds::Any(),
    "value MLP sees both agents' observations (policies only their own)");
  v("learn_log_std", c.learn_log_std, Bounds::Any(),
    "false: the free log-std stays at init_log_std (fixed exploration noise)");
  v.Section("observer", c.observer);
  v.Section("target", c.target);
}

// One agent's own step sizes, over the shared ppo values: both agents learn from the same train
// batch, but one may take larger or more steps per batch (measured: a target best response to the
// P-controller observer, trained with a 3x rate and half the minibatch, leaves that observer 37%
// less return than one trained with the shared values; docs/training.md). 0 = the ppo value.
struct AgentUpdateConfig {
  double lr = 0.0;             // Adam rate (annealed as ppo.lr when ppo.lr_anneal); 0: ppo.lr
  int num_sgd_iter = 0;        // epochs per train batch; 0: ppo.num_sgd_iter
  int sgd_minibatch_size = 0;  // samples per minibatch; 0: ppo.sgd_minibatch_size
};

template <class V>
void VisitFields(AgentUpdateConfig& c, V& v) {
  v("lr", c.lr, Bounds::NonNegative(), "this agent's Adam learning rate, 0 = ppo.lr");
  v("num_sgd_iter", c.num_sgd_iter, Bounds::Closed(0, 1000000),
    "this agent's epochs per train batch, 0 = ppo.num_sgd_iter");
  v("sgd_minibatch_size", c.sgd_minibatch_size, Bounds::Closed(0, 100000000),
    "this agent's minibatch size, 0 = ppo.sgd_minibatch_size");
}

struct PpoConfig {
  double gamma = 0.99;
  double lambda = 0.95;
  double lr = 3e-4;
  double clip_param = 0.2;
  double vf_clip_param = 10.0;
  double vf_loss_coeff = 1.0;
  double kl_coeff = 0.2;
  double kl_target = 0.01;
  double entropy_coeff = 0.0;
  double grad_clip = 0.0;  // global-norm clip; 0 = off
  int num_sgd_iter = 10;
  int sgd_minibatch_size = 128;
  int train_batch_size = 4000;
  double adam_eps = 1e-5;
  bool lr_anneal = false;  // linear learning-rate schedule from lr to 0 over train.total_steps
  bool standardize_advantages = true;
  // PopArt: the critic learns value targets in units of their running mean and std, and its output
  // layer is rescaled whenever the statistics move, so that targets of any scale (the target's
  // are negative, tens to a hundred) cannot saturate it. vf_clip_param then applies to the
  // squared error in those units.
  bool value_normalization = false;
  double value_norm_decay = 0.1;  // weight of each train batch's statistics in the running ones
  // The minibatch gradient derived by hand (learner/fused_ppo.h) instead of by autograd: the same
  // numbers to float rounding, several times faster. false keeps autograd, for checking.
  bool fused_update = true;
  // Per-agent step sizes (ppo.observer.*, ppo.target.*); see AgentUpdateConfig.
  AgentUpdateConfig observer;
  AgentUpdateConfig target;
};

// One agent's step sizes, resolved once: its non-zero AgentUpdateConfig values, else the shared
// ppo ones. lr_scale is the agent's rate over ppo.lr: the trainer anneals one schedule at ppo.lr
// and each agent scales it.
struct AgentStepSizes {
  double lr = 0.0;
  double lr_scale = 1.0;
  int num_sgd_iter = 0;
  int sgd_minibatch_size = 0;
};

inline AgentStepSizes ResolveStepSizes(const PpoConfig& ppo, const AgentUpdateConfig& u) {
  AgentStepSizes s;
  s.lr = u.lr > 0.0 ? u.lr : ppo.lr;
  s.lr_scale = s.lr / ppo.lr;
  s.num_sgd_iter = u.num_sgd_iter > 0 ? u.num_sgd_iter : ppo.num_sgd_iter;
  s.sgd_minibatch_size = u.sgd_minibatch_size > 0 ? u.sgd_minibatch_size : ppo.sgd_minibatch_size;
  return s;
}

template <class V>
void VisitFields(PpoConfig& c, V& v) {
  v("gamma", c.gamma, Bounds::Closed(0.0, 1.0), "discount");
  v("lambda", c.lambda, Bounds::Closed(0.0, 1.0), "GAE lambda");
  v("lr", c.lr, Bounds::Positive(), "Adam learning rate");
  v("clip_param", c.clip_param, Bounds::Positive(), "PPO ratio clip");
  v("vf_clip_param", c.vf_clip_param, Bounds::Positive(), "value loss clip");
  v("vf_loss_coeff", c.vf_loss_coeff, Bounds::NonNegative(), "value loss weight");
  v("kl_coeff", c.kl_coeff, Bounds::NonNegative(), "initial KL penalty coefficient");
  v("kl_target", c.kl_target, Bounds::Positive(), "KL target");
  v("entropy_coeff", c.entropy_coeff, Bounds::NonNegative(), "entropy bonus weight");
  v("grad_clip", c.grad_clip, Bounds::NonNegative(), "global gradient norm clip, 0 = off");
  v("num_sgd_iter", c.num_sgd_iter, Bounds::AtLeast(1), "epochs per train batch");
  v("sgd_minibatch_size", c.sgd_minibatch_size, Bounds::AtLeast(1), "minibatch size");
  v("train_batch_size", c.train_batch_size, Bounds::AtLeast(1), "env steps per train batch");
  v("adam_eps", c.adam_eps, Bounds::Positive(), "Adam epsilon");
  v("lr_anneal", c.lr_anneal, Bounds::Any(), "linear LR schedule to 0 over train.total_steps");
  v("standardize_advantages", c.standardize_advantages, Bounds::Any(),
    "standardise advantages per train batch");
  v("value_normalization", c.value_normalization, Bounds::Any(),
    "PopArt: value targets normalised by running statistics, output layer corrected");
  v("value_norm_decay", c.value_norm_decay, Bounds::Closed(1e-6, 1.0),
    "weight of each train batch in the running value-target statistics");
  v("fused_update", c.fused_update, Bounds::Any(),
    "hand-derived minibatch gradient (false: autograd, for checking)");
  v.Section("observer", c.observer);
  v.Section("target", c.target);
}

// The training run as a whole (shared by train-local and the learner process).
struct TrainConfig {
  long long total_steps = 800000;   // environment steps budget
  int num_envs = 64;                // env copies per sampler (actor)
  int fragment_length = 64;         // steps per fragment and copy
  int num_threads = 1;              // at::set_num_threads per process
  int checkpoint_every = 10;        // iterations between checkpoints
  int checkpoint_max_failures = 3;  // consecutive failed checkpoints that stop the run
  // Retention: after every successful checkpoint, only the newest checkpoint_keep complete ones
  // are kept, plus every one whose iteration is a multiple of checkpoint_keep_every (0 = none).
  // 5: a resume can still skip a few damaged ones, and a long run's dir stays bounded.
  int checkpoint_keep = 5;
  int checkpoint_keep_every = 0;
};

template <class V>
void VisitFields(TrainConfig& c, V& v) {
  v("total_steps", c.total_steps, Bounds::AtLeast(1), "environment steps budget");
  v("num_envs", c.num_envs, Bounds::Closed(1, 65536), "environment copies per sampler");
  v("fragment_length", c.fragment_length, Bounds::Closed(1, 100000), "steps per fragment");
  v("num_threads", c.num_threads, Bounds::Closed(1, 256), "LibTorch threads per process");
  v("checkpoint_every", c.checkpoint_every, Bounds::AtLeast(1), "iterations per checkpoint");
  v("checkpoint_max_failures", c.checkpoint_max_failures, Bounds::Closed(1, 1000000),
    "checkpoints failing in a row that stop the run");
  v("checkpoint_keep", c.checkpoint_keep, Bounds::Closed(1, 1000000),
    "newest complete checkpoints kept after each save");
  v("checkpoint_keep_every", c.checkpoint_keep_every, Bounds::Closed(0, 1000000000),
    "also keep every checkpoint whose iteration is a multiple of this (0 = none)");
}

struct Config;
// Relations between these fields (called by ValidateConfig).
Status ValidatePpoConfig(const Config& c);

}  // namespace cotrain
