// Models, weights, TorchScript export (loaded back in C++ and in /usr/bin/python3), policies.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/nn/blas.h"
#include "common/nn/checkpoint_layout.h"
#include "common/nn/export.h"
#include "common/nn/fast_math.h"
#include "common/nn/models.h"
#include "common/nn/torch_policy.h"
#include "common/nn/weights.h"
#include "learner/co_trainer.h"

namespace cotrain {
namespace {

namespace fs = std::filesystem;

fs::path TempDir(const std::string& name) {
  fs::path p =
      fs::temp_directory_path() / ("cotrain_nn_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

// Sgemm against LibTorch's mm: all four transpositions, row strides wider than the rows, beta 0
// overwriting NaNs and beta 1 accumulating; LinearForward is x W^T + b.
TEST(Blas, SgemmMatchesMmForEveryTranspositionAndLinearForwardIsAddmm) {
  torch::manual_seed(3);
  const int m = 5, n = 7, k = 3, pad = 2;
  for (bool ta : {false, true}) {
    for (bool tb : {false, true}) {
      // Buffers one row stride `pad` wider than their logical width.
      const torch::Tensor a = torch::randn({ta ? k : m, (ta ? m : k) + pad});
      const torch::Tensor b = torch::randn({tb ? n : k, (tb ? k : n) + pad});
      const torch::Tensor av = a.narrow(1, 0, ta ? m : k), bv = b.narrow(1, 0, tb ? k : n);
      const torch::Tensor want = torch::mm(ta ? av.t() : av, tb ? bv.t() : bv);
      torch::Tensor c = torch::full({m, n + pad}, std::nanf(""));
      Sgemm(ta, tb, m, n, k, a.data_ptr<float>(), static_cast<int>(a.stride(0)),
            b.data_ptr<float>(), static_cast<int>(b.stride(0)), 0.0f, c.data_ptr<float>(),
            static_cast<int>(c.stride(0)));
      EXPECT_TRUE(torch::allclose(c.narrow(1, 0, n), want, 1e-5, 1e-5)) << ta << tb;
      EXPECT_TRUE(torch::isnan(c.narrow(1, n, pad)).all().item<bool>());  // padding untouched
      Sgemm(ta, tb, m, n, k, a.data_ptr<float>(), static_cast<int>(a.stride(0)),
            b.data_ptr<float>(), static_cast<int>(b.stride(0)), 1.0f, c.data_ptr<float>(),
            static_cast<int>(c.stride(0)));
      EXPECT_TRUE(torch::allclose(c.narrow(1, 0, n), 2 * want, 1e-5, 1e-5)) << ta << tb;
    }
  }
  const torch::Tensor x = torch::randn({m, k + pad}), w = torch::randn({n, k}),
                      bias = torch::randn({n});
  torch::Tensor y = torch::empty({m, n});
  LinearForward(x.data_ptr<float>(), static_cast<int>(x.stride(0)), m, k, w.data_ptr<float>(),
                bias.data_ptr<float>(), n, y.data_ptr<float>());
  EXPECT_TRUE(torch::allclose(y, torch::addmm(bias, x.narrow(1, 0, k), w.t()), 1e-5, 1e-5));
  std::printf("Sgemm: %s\n", SgemmIsDirect() ? "the BLAS directly" : "LibTorch's addmm");
}

// The project's small-product kernel (SmallSgemmInUse) against LibTorch's mm over the shapes it
// takes and the edges of its register blocks: rows 1..13 and 128 (blocks of 6 and every
// remainder), outputs 1..64 wide (blocks of 16, 8 and masked lanes), inner dimensions 1..130,
// every transposition, strides wider than the rows, beta 0 over NaNs and beta 1; then the same
// products with the kernel switched off (the BLAS) agree with it.
TEST(Blas, TheSmallProductKernelMatchesMmAtEveryBlockEdge) {
  torch::manual_seed(4);
  int small = 0;
  for (int m : {1, 5, 6, 7, 13, 128}) {
    for (int n : {1, 2, 6, 8, 9, 15, 16, 17, 31, 64, 70}) {
      for (int k : {1, 3, 16, 64, 130}) {
        small += SmallSgemmInUse(n, k) ? 1 : 0;
        for (int t = 0; t < 4; ++t) {
          const bool ta = t & 1, tb = t & 2;
          const int pad = 3;
          const torch::Tensor a = torch::randn({ta ? k : m, (ta ? m : k) + pad});
          const torch::Tensor b = torch::randn({tb ? n : k, (tb ? k : n) + pad});
          const torch::Tensor av = a.narrow(1, 0, ta ? m : k), bv = b.narrow(1, 0, tb ? k : n);
          const torch::Tensor want = torch::mm(ta ? av.t() : av, tb ? bv.t() : bv);
          const torch::Tensor c0 = torch::randn({m, n});
          torch::Tensor results[2];
          for (int blas = 0; blas < 2; ++blas) {
            SetSmallSgemmEnabled(blas == 0);
            torch::Tensor c = torch::full({m, n + pad}, std::nanf(""));
            Sgemm(ta, tb, m, n, k, a.data_ptr<float>(), static_cast<int>(a.stride(0)),
                  b.data_ptr<float>(), static_cast<int>(b.stride(0)), 0.0f, c.data_ptr<float>(),
                  static_cast<int>(c.stride(0)));
            const std::string where = "m " + std::to_string(m) + " n " + std::to_string(n) + " k " +
                                      std::to_string(k) + " ta " + std::to_string(ta) + " tb " +
                                      std::to_string(tb) + " blas " + std::to_string(blas);
            EXPECT_TRUE(torch::allclose(c.narrow(1, 0, n), want, 1e-4, 1e-4)) << where;
            EXPECT_TRUE(torch::isnan(c.narrow(1, n, pad)).all().item<bool>()) << where;
            c.narrow(1, 0, n).copy_(c0);
            Sgemm(ta, tb, m, n, k, a.data_ptr<float>(), static_cast<int>(a.stride(0)),
                  b.data_ptr<float>(), static_cast<int>(b.stride(0)), 1.0f, c.data_ptr<float>(),
                  static_cast<int>(c.stride(0)));
            EXPECT_TRUE(torch::allclose(c.narrow(1, 0, n), c0 + want, 1e-4, 1e-4)) << where;
            EXPECT_TRUE(torch::isnan(c.narrow(1, n, pad)).all().item<bool>()) << where;
            results[blas] = c.narrow(1, 0, n).clone();
          }
          SetSmallSgemmEnabled(true);
          EXPECT_TRUE(torch::allclose(results[0], results[1], 1e-4, 1e-4));
        }
      }
    }
  }
  // On a CPU without AVX2 + FMA every product goes to the BLAS; this machine has them.
  std::printf("shapes the small kernel takes: %d of %d\n", small, 6 * 11 * 5);
  if (FastMathVectorised()) {
    EXPECT_GT(small, 200);
    EXPECT_TRUE(SmallSgemmInUse(64, 64));
    EXPECT_FALSE(SmallSgemmInUse(256, 256));
  }
}

// LinearForwardAsLibTorch is torch::nn::Linear bit for bit at the shapes the policies' layers
// have (rows of the evaluation's batches, inputs 4-256 wide, outputs 1-256 wide), so that
// ModulePolicy gives the numbers the module itself gives.
TEST(Blas, LinearForwardAsLibTorchIsLinearBitForBit) {
  torch::NoGradGuard ng;
  torch::manual_seed(3);
  ASSERT_TRUE(SgemmIsDirect());  // the BLAS path is the one under test
  for (const int rows : {1, 2, 5, 20, 60, 64, 128}) {
    for (const int in : {4, 6, 10, 32, 64, 256}) {
      for (const int out : {1, 2, 32, 64, 256}) {
        torch::nn::Linear lin(in, out);
        const torch::Tensor x = torch::randn({rows, in}) * 3.0;
        const torch::Tensor want = lin->forward(x).contiguous();
        std::vector<float> got(static_cast<size_t>(rows) * out, std::nanf(""));
        LinearForwardAsLibTorch(x.data_ptr<float>(), in, rows, in, lin->weight.data_ptr<float>(),
                                lin->bias.data_ptr<float>(), out, got.data());
        const float* w = want.data_ptr<float>();
        int64_t differ = 0;
        for (size_t i = 0; i < got.size(); ++i) differ += got[i] != w[i] ? 1 : 0;
        ASSERT_EQ(differ, 0) << rows << " x " << in << " -> " << out;
      }
    }
  }
}

TEST(Gaussian, LogProbMatchesClosedForm) {
  const torch::Tensor a = torch::tensor({0.3, -1.7, 2.5}, torch::kFloat64);
  const torch::Tensor m = torch::tensor({0.1, 0.5, -0.2}, torch::kFloat64);
  const torch::Tensor ls = torch::tensor({-0.5, 0.0, 0.7}, torch::kFloat64);
  const torch::Tensor lp = GaussianLogProb(a, m, ls);
  for (int i = 0; i < 3; ++i) {
    const double s = std::exp(ls[i].item<double>());
    const double x = a[i].item<double>(), mu = m[i].item<double>();
    const double want = std::log(1.0 / (s * std::sqrt(2.0 * M_PI)) *
                                 std::exp(-(x - mu) * (x - mu) / (2.0 * s * s)));
    EXPECT_NEAR(lp[i].item<double>(), want, 1e-12);
  }
  EXPECT_NEAR(GaussianEntropy(torch::tensor({0.0}, torch::kFloat64)).item<double>(),
              0.5 * std::log(2.0 * M_PI * M_E), 1e-12);
}

TEST(Gaussian, KlClosedFormAndNonNegative) {
  const double m1 = 0.2, s1 = 0.5, m2 = -0.3, s2 = 1.3;
  const double want = std::log(s2 / s1) + (s1 * s1 + (m1 - m2) * (m1 - m2)) / (2 * s2 * s2) - 0.5;
  const auto kl = GaussianKl(
      torch::tensor({m1}, torch::kFloat64), torch::tensor({std::log(s1)}, torch::kFloat64),
      torch::tensor({m2}, torch::kFloat64), torch::tensor({std::log(s2)}, torch::kFloat64));
  EXPECT_NEAR(kl.item<double>(), want, 1e-12);
  const auto same = GaussianKl(torch::tensor({m1}), torch::tensor({0.1}), torch::tensor({m1}),
                               torch::tensor({0.1}));
  EXPECT_NEAR(same.item<float>(), 0.0f, 1e-7);
}

// The initial log-std (the output bias) follows init_log_std with either weight initialisation;
// configs/paper.yaml runs without orthogonal initialisation.
TEST(Models, InitLogStdWithAndWithoutOrthogonalInit) {
  for (bool ortho : {true, false}) {
    ModelConfig mc;
    mc.hidden = {16, 8};
    mc.orthogonal_init = ortho;
    mc.init_log_std = -0.7;
    GaussianPolicy pi(6, mc);
    EXPECT_FLOAT_EQ(pi->net->layers.back()->bias[1].item<float>(), -0.7f) << "orthogonal " << ortho;
  }
}

// The log-std cap holds in the module's forward and in the exported TorchScript.
TEST(Models, LogStdCapInForwardAndExport) {
  for (bool free : {false, true}) {
    ModelConfig mc;
    mc.hidden = {8};
    mc.free_log_std = free;
    mc.init_log_std = 1.5;
    mc.log_std_max = -0.25;
    GaussianPolicy pi(4, mc);
    const torch::Tensor obs = torch::randn({7, 4});
    auto [mean, ls] = pi->forward(obs);
    EXPECT_LE(ls.max().item<float>(), -0.25f) << "free " << free;
    torch::jit::Module m = BuildScriptModule(pi, AgentId::kTarget);
    auto out = m.get_method("distribution")({obs}).toTuple();
    EXPECT_LE(out->elements()[1].toTensor().max().item<float>(), -0.25f) << "free " << free;
    EXPECT_TRUE(torch::allclose(out->elements()[1].toTensor(), ls));
  }
}

// Building a CoTrainer (its initial weights come from config.seed) leaves LibTorch's global
// generator where it was, and the same seed gives the same initial weights.
TEST(Models, InitialWeightsLeaveTheGlobalGeneratorAlone) {
  torch::manual_seed(123);
  const torch::Tensor expected = torch::rand({8});
  torch::manual_seed(123);
  Config cfg;
  cfg.seed = 7;
  std::vector<NamedTensor> first;
  {
    CoTrainer a(cfg);
    first = a.Weights().agents[0];
  }
  EXPECT_TRUE(torch::equal(torch::rand({8}), expected));
  CoTrainer b(cfg);
  ASSERT_EQ(b.Weights().agents[0].size(), first.size());
  for (size_t i = 0; i < first.size(); ++i) {
    EXPECT_EQ(b.Weights().agents[0][i].data, first[i].data) << first[i].name;
  }
  cfg.seed = 8;
  CoTrainer c(cfg);
  EXPECT_NE(c.Weights().agents[0][0].data, first[0].data);
}

TEST(Models, ShapesAndFreeLogStd) {
  ModelConfig mc;
  mc.hidden = {16, 8};
  GaussianPolicy pi(6, mc);
  auto [mean, ls] = pi->forward(torch::randn({5, 6}));
  EXPECT_EQ(mean.sizes(), (std::vector<int64_t>{5, 1}));
  EXPECT_EQ(ls.sizes(), (std::vector<int64_t>{5, 1}));
  mc.free_log_std = true;
  mc.init_log_std = -0.5;
  GaussianPolicy pf(4, mc);
  auto [m2, l2] = pf->forward(torch::randn({3, 4}));
  EXPECT_EQ(m2.sizes(), (std::vector<int64_t>{3, 1}));
  EXPECT_FLOAT_EQ(l2[2][0].item<float>(), -0.5f);
  ValueNet vf(6, mc);
  EXPECT_EQ(vf->forward(torch::randn({7, 6})).sizes(), (std::vector<int64_t>{7}));
}

TEST(Weights, RoundTripAndMismatch) {
  ModelConfig mc;
  GaussianPolicy a(6, mc), b(6, mc);
  const auto w = ModuleToNamedTensors(*a);
  ASSERT_TRUE(NamedTensorsToModule(w, *b, "b").ok());
  const torch::Tensor x = torch::randn({4, 6});
  EXPECT_TRUE(torch::equal(a->forward(x).first, b->forward(x).first));
  auto bad = w;
  bad[0].shape = {1, 2};
  const Status st = NamedTensorsToModule(bad, *b, "b");
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("shape"), std::string::npos) << st.message();
  GaussianPolicy c(4, mc);
  EXPECT_FALSE(NamedTensorsToModule(w, *c, "c").ok());
}

// Exported files: C++ jit load matches the module; /usr/bin/python3 (Debian torch) loads them and
// matches to 1e-6.
TEST(Export, TorchScriptMatchesInCppAndPython) {
  Config cfg;
  cfg.seed = 3;
  CoTrainer trainer(cfg);
  const fs::path dir = TempDir("export");
  ASSERT_TRUE(trainer.Export(dir.string()).ok());
  torch::NoGradGuard ng;
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentId id = static_cast<AgentId>(a);
    const int d = ObsDim(id);
    const fs::path file = dir / (std::string(AgentName(id)) + ".pt");
    ASSERT_TRUE(fs::exists(file));
    torch::jit::ExtraFilesMap extra{{"meta.json", ""}};
    torch::jit::Module m = torch::jit::load(file.string(), c10::nullopt, extra);
    EXPECT_NE(extra["meta.json"].find(AgentName(id)), std::string::npos);
    EXPECT_NE(extra["meta.json"].find("observation_names"), std::string::npos);
    const torch::Tensor obs = torch::rand({9, d}) * 2 - 1;
    GaussianPolicy pi = trainer.learner(id).model()->pi;
    auto [mean, ls] = pi->forward(obs);
    const torch::Tensor fwd = m.forward({obs}).toTensor();
    EXPECT_EQ(fwd.sizes(), (std::vector<int64_t>{9, 1}));
    EXPECT_LT((fwd - mean.clamp(-1, 1)).abs().max().item<float>(), 1e-6);
    auto dist = m.get_method("distribution")({obs}).toTuple();
    EXPECT_LT((dist->elements()[0].toTensor() - mean).abs().max().item<float>(), 1e-6);
    EXPECT_LT((dist->elements()[1].toTensor() - ls).abs().max().item<float>(), 1e-6);

    // Python: a fixed observation grid, compared with the C++ module's outputs.
    const torch::Tensor grid = torch::linspace(-1, 1, 5 * d).reshape({5, d});
    const torch::Tensor want = pi->forward(grid).first.clamp(-1, 1);
    std::ostringstream py;
    py.precision(9);  // the reference values must carry float32's full precision
    py << "import torch, json\n"
       << "m = torch.jit.load('" << file.string() << "')\n"
       << "x = torch.linspace(-1, 1, " << 5 * d << ").reshape(5, " << d << ")\n"
       << "y = m(x)\n"
       << "assert tuple(y.shape) == (5, 1), y.shape\n"
       << "want = torch.tensor([";
    for (int i = 0; i < 5; ++i) py << want[i][0].item<float>() << ",";
    py << "]).reshape(5, 1)\n"
       << "assert (y - want).abs().max().item() < 1e-6, (y, want)\n"
       << "mu, ls = m.distribution(x)\n"
       << "assert tuple(ls.shape) == (5, 1)\n"
       << "extra = {'meta.json': ''}\n"
       << "torch.jit.load('" << file.string() << "', _extra_files=extra)\n"
       << "meta = json.loads(extra['meta.json'])\n"
       << "assert meta['agent'] == '" << AgentName(id) << "'\n"
       << "print('ok', y.shape)\n";
    const fs::path script = dir / "check.py";
    std::ofstream(script) << py.str();
    std::ostringstream os;
    os.precision(9);
    const std::string cmd =
        "/usr/bin/python3 " + script.string() + " > " + (dir / "py.out").string() + " 2>&1";
    const int rc = std::system(cmd.c_str());
    std::ifstream in(dir / "py.out");
    std::stringstream out;
    out << in.rdbuf();
    EXPECT_EQ(rc, 0) << out.str();
  }
  fs::remove_all(dir);
}

// `agent`'s exported policy (dir/export/<agent>.pt, the ts: scheme) and its checkpoint (the
// ckpt: scheme on dir) choose the same actions for three observations.
void ExpectTsAndCkptActAlike(const fs::path& dir, AgentId agent, const Config& cfg) {
  const std::string file = (dir / "export" / (AgentName(agent) + std::string(".pt"))).string();
  auto ts = MakePolicy("ts:" + file, agent, cfg);
  ASSERT_TRUE(ts.ok()) << ts.status().message();
  auto ck = MakePolicy("ckpt:" + dir.string(), agent, cfg);
  ASSERT_TRUE(ck.ok()) << ck.status().message();
  std::vector<float> obs(3 * static_cast<size_t>(ObsDim(agent)));
  for (size_t i = 0; i < obs.size(); ++i) obs[i] = std::sin(0.7 * i);
  ActInput in;
  in.batch = 3;
  in.obs = obs.data();
  float a1[3], a2[3];
  (*ts)->Act(in, a1);
  (*ck)->Act(in, a2);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(a1[i], a2[i], 1e-6);
}

// ModulePolicy's raw forward acts exactly as its module: the mean of pi->forward, clamped to
// [-1, 1], for both agents, a free and a learned log-std, two widths, and inputs large enough to
// saturate the clamp.
TEST(Policies, ModulePolicyActsAsItsModule) {
  torch::NoGradGuard ng;
  torch::manual_seed(5);
  for (const AgentId agent : {AgentId::kObserver, AgentId::kTarget}) {
    for (const bool free_log_std : {true, false}) {
      for (const int width : {32, 64}) {
        ModelConfig mc;
        mc.hidden = {width, width};
        mc.free_log_std = free_log_std;
        GaussianPolicy pi(ObsDim(agent), mc);
        for (auto& p : pi->parameters()) p.add_(torch::randn_like(p) * 0.5);  // not the init
        ModulePolicy policy(pi, agent, "module");
        for (const int batch : {1, 20, 60}) {
          const torch::Tensor obs = torch::randn({batch, ObsDim(agent)}) * 4.0;
          const torch::Tensor want = pi->forward(obs).first.clamp(-1.0, 1.0).contiguous();
          std::vector<float> got(static_cast<size_t>(batch), std::nanf(""));
          ActInput in;
          in.batch = batch;
          in.obs = obs.data_ptr<float>();
          policy.Act(in, got.data());
          int clamped = 0;
          for (int i = 0; i < batch; ++i) {
            ASSERT_EQ(got[i], want.data_ptr<float>()[i])
                << AgentName(agent) << " free " << free_log_std << " width " << width << " row "
                << i;
            clamped += std::abs(got[i]) == 1.0f ? 1 : 0;
          }
          if (batch == 60) {
            EXPECT_GT(clamped, 0) << "no input saturated the clamp";
          }
        }
      }
    }
  }
}

TEST(Policies, TsAndCkptSchemes) {
  RegisterTorchPolicies();
  Config cfg;
  CoTrainer trainer(cfg);
  const fs::path dir = TempDir("schemes");
  ASSERT_TRUE(trainer.Export((dir / "export").string()).ok());
  ASSERT_TRUE(trainer.SaveCheckpoint(dir.string()).ok());
  ExpectTsAndCkptActAlike(dir, AgentId::kObserver, cfg);
  // The target's file as an observer: wrong shape, clear error.
  auto wrong = MakePolicy("ts:" + (dir / "export" / "target.pt").string(), AgentId::kObserver, cfg);
  EXPECT_FALSE(wrong.ok());
  auto missing = MakePolicy("ts:/nonexistent.pt", AgentId::kObserver, cfg);
  EXPECT_FALSE(missing.ok());
  fs::remove_all(dir);
}

// Per-agent widths survive the checkpoint, the ckpt: loader and the TorchScript export: the
// narrower target acts the same from all three.
// model.target.init_log_std: the target's fixed std is its own, in training and in its export;
// the observer keeps the shared one.
TEST(Policies, PerAgentStdThroughTheLearnerAndTheExport) {
  Config cfg;
  cfg.model.free_log_std = true;
  cfg.model.learn_log_std = false;
  cfg.model.init_log_std = -0.2;
  cfg.model.log_std_max = -0.2;
  cfg.model.target.init_log_std = -0.5;
  CoTrainer trainer(cfg);
  EXPECT_FLOAT_EQ(trainer.learner(AgentId::kTarget).model()->pi->log_std.item<float>(), -0.5f);
  EXPECT_FLOAT_EQ(trainer.learner(AgentId::kObserver).model()->pi->log_std.item<float>(), -0.2f);
  const fs::path dir = TempDir("per_agent_std");
  ASSERT_TRUE(trainer.Export((dir / "export").string()).ok());
  const torch::Tensor obs = torch::randn({3, ObsDim(AgentId::kTarget)});
  torch::jit::Module m = torch::jit::load((dir / "export" / "target.pt").string());
  auto out = m.get_method("distribution")({obs}).toTuple();
  EXPECT_TRUE(torch::allclose(out->elements()[1].toTensor(), torch::full({3, 1}, -0.5)));
  fs::remove_all(dir);
}

TEST(Policies, PerAgentWidthsThroughCheckpointAndExport) {
  RegisterTorchPolicies();
  Config cfg;
  cfg.model.hidden = {24, 24};
  cfg.model.target.hidden = {8, 8};
  cfg.model.target.vf_hidden = {6};
  CoTrainer trainer(cfg);
  const fs::path dir = TempDir("per_agent");
  ASSERT_TRUE(trainer.Export((dir / "export").string()).ok());
  ASSERT_TRUE(trainer.SaveCheckpoint(dir.string()).ok());
  ExpectTsAndCkptActAlike(dir, AgentId::kTarget, cfg);
  ExpectTsAndCkptActAlike(dir, AgentId::kObserver, cfg);
  Result<std::string> latest = LatestCheckpointDir(dir.string());
  ASSERT_TRUE(latest.ok()) << latest.status().message();
  CoTrainer resumed(cfg);
  const Status loaded = resumed.LoadCheckpoint(*latest);
  ASSERT_TRUE(loaded.ok()) << loaded.message();
  EXPECT_EQ(resumed.learner(AgentId::kTarget).model()->vf->net->layers[0]->weight.size(0), 6);
  // The same checkpoint under shared widths does not fit, and says so.
  Config shared = cfg;
  shared.model.target = AgentModelConfig{};
  CoTrainer other(shared);
  const Status refused = other.LoadCheckpoint(*latest);
  EXPECT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("different model config"), std::string::npos)
      << refused.message();
  fs::remove_all(dir);
}

}  // namespace
}  // namespace cotrain
