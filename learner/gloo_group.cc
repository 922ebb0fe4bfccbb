#include "learner/gloo_group.h"

#include <gloo/algorithm.h>
#include <gloo/allreduce_halving_doubling.h>
#include <gloo/broadcast_one_to_all.h>
#include <gloo/rendezvous/context.h>
#include <gloo/rendezvous/prefix_store.h>
#include <gloo/rendezvous/store.h>
#include <gloo/transport/tcp/device.h>
#include <netdb.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <thread>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#include <vector>

#include "common/nn/torch_policy.h"
#include "common/util/cpu_affinity.h"
#include "common/util/host_port.h"

namespace cotrain {

namespace {

using Clock = std::chrono::steady_clock;

// Gloo's rendezvous over c10d's store.
class StoreAdapter : public gloo::rendezvous::Store {
 public:
  explicit StoreAdapter(c10::intrusive_ptr<c10d::Store> store) : store_(std::move(store)) {}
  void set(const std::string& key, const std::vector<char>& data) override {
    store_->set(key, std::vector<uint8_t>(data.begin(), data.end()));
  }
  std::vector<char> get(const std::string& key) override {
    const std::vector<uint8_t> v = store_->get(key);
    return {v.begin(), v.end()};
  }
  void wait(const std::vector<std::string>& keys) override { store_->wait(keys); }
  void wait(const std::vector<std::string>& keys,
            const std::chrono::milliseconds& timeout) override {
    store_->wait(keys, timeout);
  }

 private:
  c10::intrusive_ptr<c10d::Store> store_;
};

// The sum of two ranks' buffers in one exchange: each rank sends its whole `data` (straight from
// the caller's buffer: Gloo's AllreduceRing first copies it into an outbox) into the peer's inbox,
// receives the peer's and adds it, data += inbox: a + b on one rank and b + a on the other, the
// same floats. The ring then also sends a notification that the inbox is free again, and waits
// for the peer's: a second message each way and a second wait for the peer in every call, about
// a third of a small sum's time. Small sums skip it, and their two inboxes alternate instead: a
// rank can start call k + 1 only once it holds the peer's data of call k, which the peer sent
// after it had finished call k - 1, so the inbox that call k + 1 writes (call k - 1's) has been
// read. Large sums keep the notification: a send larger than the socket's buffers blocks until
// the peer reads, and one that the peer is not yet reading (it is still adding the last call's)
// holds up the peer's own send: 135,000 floats took 190-200 us a call against 130 us with it.
// Pairs are in sync mode: send() writes from `data` in the calling thread.
template <typename T>
class TwoRankSum : public gloo::Algorithm {
 public:
  // Largest sum sent without the notification: far below the sockets' buffers (Linux: >= 200 KB).
  static constexpr size_t kMaxBytesWithoutNotification = 64 * 1024;

  TwoRankSum(const std::shared_ptr<gloo::Context>& context, T* data, int count)
      : gloo::Algorithm(context),
        data_(data),
        count_(count),
        notify_(static_cast<size_t>(count) * sizeof(T) > kMaxBytesWithoutNotification) {
    const size_t bytes = static_cast<size_t>(count) * sizeof(T);
    auto& peer = this->getRightPair();  // with two ranks, also the left one
    for (int i = 0; i < (notify_ ? 1 : 2); ++i) {
      inbox_[i].resize(static_cast<size_t>(count));
      const auto slot = this->context_->nextSlot();
      send_[i] = peer->createSendBuffer(slot, data_, bytes);
      recv_[i] = peer->createRecvBuffer(slot, inbox_[i].data(), bytes);
    }
    if (notify_) {
      const auto slot = this->context_->nextSlot();
      send_ready_ = peer->createSendBuffer(slot, &dummy_, sizeof(dummy_));
      recv_ready_ = peer->createRecvBuffer(slot, &dummy_, sizeof(dummy_));
    }
  }

  void run() override {
    if (count_ == 0) return;
    const int i = parity_;
    if (!notify_) parity_ = 1 - parity_;
    send_[i]->send();
    recv_[i]->waitRecv();
    send_[i]->waitSend();  // data_ is the send's source until here
    gloo::ReductionFunction<T>::sum->call(data_, inbox_[i].data(), static_cast<size_t>(count_));
    if (notify_) {
      send_ready_->send();  // our inbox is free for the next call's data
      recv_ready_->waitRecv();
    }
  }

 private:
  T* data_;
  const int count_;
  const bool notify_;
  int parity_ = 0;  // the inbox (and slot) of the next call
  std::vector<T> inbox_[2];
  int dummy_ = 0;
  std::unique_ptr<gloo::transport::Buffer> send_[2], recv_[2], send_ready_, recv_ready_;
};

// The sum over the ranks of data[0, n), in place, as a Gloo algorithm bound to `data` (its slots
// taken now, in the caller's order). Every rank must end with the same bits, or the ranks' weights
// drift apart. With two ranks one exchange (TwoRankSum) gives a + b on one and b + a on the
// other: the same floats. From three on the ring adds in another order on each rank (rank 0
// (g0 + g2) + g1, rank 1 (g1 + g0) + g2: other bits,
// LearnerGroup.BoundSumsAreTheCopyingSumsInPlace), so there halving-doubling runs: each part of the
// buffer is reduced on one rank and copied to the others, in about 2 log2(N) steps instead of the
// ring's 2 (N - 1).
template <typename T>
std::unique_ptr<gloo::Algorithm> MakeSum(const std::shared_ptr<gloo::Context>& context, T* data,
                                         int64_t n) {
  if (context->size == 2) {
    return std::make_unique<TwoRankSum<T>>(context, data, static_cast<int>(n));
  }
  return std::make_unique<gloo::AllreduceHalvingDoubling<T>>(context, std::vector<T*>{data},
                                                             static_cast<int>(n));
}

// Returns once a TCP connection to host:port succeeds (closing it at once), false if none did
// before `deadline`. Tries every 10 ms: c10d::TCPStore's client, when refused, sleeps a whole
// second before it tries again, so a rank that starts a moment before rank 0 listens lost ~1 s
// of every run's start (the learner ranks then listened for their actors that much later).
bool WaitUntilListening(const std::string& host, int port, Clock::time_point deadline) {
  const std::string service = std::to_string(port);
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  while (true) {
    addrinfo* found = nullptr;
    if (getaddrinfo(host.c_str(), service.c_str(), &hints, &found) == 0) {
      bool connected = false;
      for (addrinfo* a = found; a != nullptr && !connected; a = a->ai_next) {
        const int fd = socket(a->ai_family, a->ai_socktype, a->ai_protocol);
        if (fd < 0) continue;
        connected = connect(fd, a->ai_addr, a->ai_addrlen) == 0;
        close(fd);
      }
      freeaddrinfo(found);
      if (connected) return true;
    }  // else the name does not resolve yet (e.g. rank 0's pod is not up): try again
    if (Clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

class GlooChannel : public CollectiveChannel {
 public:
  GlooChannel(std::shared_ptr<gloo::rendezvous::Context> context, std::string name,
              double timeout_s)
      : context_(std::move(context)), name_(std::move(name)), timeout_s_(timeout_s) {}

  int rank() const override { return context_->rank; }
  int world_size() const override { return context_->size; }
  double seconds() const override { return seconds_; }

  Status SumFloats(float* data, int64_t n) override { return Sum(data, n, &float_sums_); }
  Status SumDoubles(double* data, int64_t n) override { return Sum(data, n, &double_sums_); }
  std::unique_ptr<BoundSum> BindFloats(float* data, int64_t n) override;
  Status BroadcastFloats(float* data, int64_t n) override { return Broadcast(data, n); }
  Status BroadcastDoubles(double* data, int64_t n) override { return Broadcast(data, n); }

 private:
  friend class GlooBoundSum;

  // One sum (MakeSum) per size, over its own buffer: Gloo's algorithms bind their buffers and take
  // slots at construction, and the sizes come in the same order on every rank, so the slots match.
  template <typename T>
  struct Ring {
    std::vector<T> buffer;
    std::unique_ptr<gloo::Algorithm> algorithm;
  };

  // Runs `collective` as the call `what` of n values: timed, with Gloo's exceptions (a peer gone
  // or past the timeout) kept as this channel's error, which every later call returns.
  template <typename Fn>
  Status Guarded(const char* what, int64_t n, Fn&& collective) {
    if (n <= 0) return OkStatus();
    if (!error_.ok()) return error_;
    const auto start = Clock::now();
    try {
      collective();
    } catch (const std::exception& e) {
      error_ = Failed(std::string(what) + " of " + std::to_string(n) + " values", FirstLineOf(e));
    }
    seconds_ += std::chrono::duration<double>(Clock::now() - start).count();
    return error_;
  }

  template <typename T>
  Status Sum(T* data, int64_t n, std::map<int64_t, Ring<T>>* rings) {
    return Guarded("sum", n, [&] {
      Ring<T>& ring = (*rings)[n];
      if (!ring.algorithm) {
        ring.buffer.resize(static_cast<size_t>(n));
        ring.algorithm = MakeSum(context_, ring.buffer.data(), n);
      }
      std::copy(data, data + n, ring.buffer.data());
      ring.algorithm->run();
      std::copy(ring.buffer.data(), ring.buffer.data() + n, data);
    });
  }

  template <typename T>
  Status Broadcast(T* data, int64_t n) {
    return Guarded("broadcast", n, [&] {
      gloo::BroadcastOneToAll<T> b(context_, std::vector<T*>{data}, static_cast<size_t>(n), 0);
      b.run();
    });
  }

  Status Failed(const std::string& what, const std::string& why) const {
    const int me = rank(), size = world_size();
    const std::string peer = size == 2 ? "rank " + std::to_string(1 - me)
                                       : "a peer rank (of " + std::to_string(size) + ")";
    return Unavailable("learner rank " + std::to_string(me) + ": the " + name_ + " channel's " +
                       what + " failed (" + why + "): " + peer +
                       " has exited, crashed or not answered within " +
                       std::to_string(static_cast<int>(timeout_s_)) +
                       " s; the group cannot go on (resume every rank with --resume)");
  }

  std::shared_ptr<gloo::rendezvous::Context> context_;
  std::string name_;
  double timeout_s_;
  std::map<int64_t, Ring<float>> float_sums_;
  std::map<int64_t, Ring<double>> double_sums_;
  Status error_;
  double seconds_ = 0.0;
};

// MakeSum on the caller's buffer: the channel's copies into and out of its own buffer are gone.
class GlooBoundSum : public BoundSum {
 public:
  GlooBoundSum(GlooChannel* channel, float* data, int64_t n) : channel_(channel), n_(n) {
    if (n <= 0) return;
    // Made here, in the caller's order (the ring takes its slot at construction); a peer gone
    // already surfaces at the first Run(), as a call's failure.
    (void)channel_->Guarded("binding of a sum", n,
                            [&] { ring_ = MakeSum(channel_->context_, data, n); });
  }
  Status Run() override {
    if (n_ > 0 && ring_ == nullptr && channel_->error_.ok()) {
      return Internal("a bound sum of " + std::to_string(n_) + " values was never made");
    }
    return channel_->Guarded("sum", n_, [&] { ring_->run(); });
  }

 private:
  GlooChannel* channel_;
  int64_t n_;
  std::unique_ptr<gloo::Algorithm> ring_;
};

std::unique_ptr<BoundSum> GlooChannel::BindFloats(float* data, int64_t n) {
  return std::make_unique<GlooBoundSum>(this, data, n);
}

}  // namespace

Result<HostPort> ParseRendezvous(const std::string& addr) {
  Result<HostPort> hp = ParseHostPort(addr, "--rendezvous");
  if (!hp.ok()) return hp.status();
  if (hp->host.empty() || hp->port == 0) {
    return InvalidArgument("--rendezvous '" + addr + "': give rank 0's HOST and a PORT of 1-65535");
  }
  return hp;
}

int FreeLoopbackPort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  int port = -1;
  if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0) {
    port = ntohs(a.sin_port);
  }
  close(fd);
  return port;
}

namespace {

// The options' ranges (each error names its flag); the rendezvous address is checked by
// ParseRendezvous.
Status CheckGroupOptions(const GroupOptions& o) {
  if (o.world_size < 2) {
    return InvalidArgument("--world-size " + std::to_string(o.world_size) +
                           ": a learner group has at least 2 ranks");
  }
  if (o.rank < 0 || o.rank >= o.world_size) {
    return InvalidArgument("--rank " + std::to_string(o.rank) + " is outside 0.." +
                           std::to_string(o.world_size - 1) + " (--world-size " +
                           std::to_string(o.world_size) + ")");
  }
  if (!(o.timeout_s >= 1.0 && o.timeout_s <= 86400.0)) {
    return InvalidArgument("--group-timeout " + std::to_string(o.timeout_s) +
                           ": must be 1-86400 s");
  }
  if (o.cpu != -1) {
    const std::vector<int> allowed = AllowedCpus();
    if (!std::binary_search(allowed.begin(), allowed.end(), o.cpu)) {
      return InvalidArgument("--rank-cpu " + std::to_string(o.cpu) +
                             " is not among the CPUs this process may use (" +
                             FormatCpuList(allowed) + ")");
    }
  }
  return OkStatus();
}

// The address the other ranks reach this one at: --group-host, else 127.0.0.1 for a loopback
// rendezvous, else this host's name.
Result<std::string> OwnGroupHost(const GroupOptions& o, const std::string& rendezvous_host) {
  if (!o.host.empty()) return o.host;
  if (IsLoopbackHost(rendezvous_host)) return std::string("127.0.0.1");
  char name[256] = {0};
  if (gethostname(name, sizeof(name) - 1) != 0) {
    return Internal("gethostname failed; give --group-host");
  }
  return std::string(name);
}

// One channel of the group: a full mesh of Gloo pairs named `name` in the store, each pair read
// by the calling thread. Throws what Gloo throws.
std::unique_ptr<GlooChannel> ConnectChannel(const GroupOptions& o, const std::string& name,
                                            StoreAdapter& store,
                                            std::shared_ptr<gloo::transport::Device> device,
                                            std::chrono::milliseconds timeout) {
  gloo::rendezvous::PrefixStore prefixed(name, store);
  auto context = std::make_shared<gloo::rendezvous::Context>(o.rank, o.world_size);
  context->setTimeout(timeout);
  context->connectFullMesh(prefixed, device);
  // The calling thread reads its own socket (no busy polling): a few syscalls per message
  // instead of hand-offs between Gloo's event loop and the caller.
  for (int i = 0; i < o.world_size; ++i) {
    if (i != o.rank) context->getPair(i)->setSync(true, false);
  }
  return std::make_unique<GlooChannel>(context, name, o.timeout_s);
}

}  // namespace

Result<std::unique_ptr<LearnerGroup>> ConnectLearnerGroup(const GroupOptions& o) {
  if (const Status st = CheckGroupOptions(o); !st.ok()) return st;
  Result<HostPort> hp = ParseRendezvous(o.rendezvous);
  if (!hp.ok()) return hp.status();
  const std::string host = hp->host;
  const int port = hp->port;
  Result<std::string> own = OwnGroupHost(o, host);
  if (!own.ok()) return own.status();
  const auto timeout = std::chrono::milliseconds(static_cast<int64_t>(o.timeout_s * 1000.0));
  auto group = std::make_unique<LearnerGroup>();
  const auto rendezvous_failed = [&](const std::string& why) {
    return Unavailable("learner rank " + std::to_string(o.rank) + " of " +
                       std::to_string(o.world_size) + ": rendezvous at " + o.rendezvous +
                       " failed (" + why + "); every rank must start within " +
                       std::to_string(static_cast<int>(o.timeout_s)) +
                       " s of each other, with the same --rendezvous and --world-size");
  };
  const Clock::time_point deadline = Clock::now() + timeout;
  if (o.rank != 0 && !WaitUntilListening(host, port, deadline)) {
    return rendezvous_failed("rank 0's store at " + o.rendezvous + " did not accept a connection");
  }
  try {
    c10d::TCPStoreOptions so;
    so.port = static_cast<uint16_t>(port);
    so.isServer = o.rank == 0;
    so.numWorkers = static_cast<size_t>(o.world_size);
    so.waitWorkers = false;
    // What is left of the timeout after waiting for rank 0's store (at least 1 s).
    so.timeout =
        std::max(std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()),
                 std::chrono::milliseconds(1000));
    auto store = c10::make_intrusive<c10d::TCPStore>(host, so);
    StoreAdapter adapter(store);
    gloo::transport::tcp::attr attr;
    attr.hostname = *own;
    std::shared_ptr<gloo::transport::Device> device = gloo::transport::tcp::CreateDevice(attr);
    for (int a = 0; a < kNumAgents; ++a) {
      group->agents[a] =
          ConnectChannel(o, AgentName(static_cast<AgentId>(a)), adapter, device, timeout);
    }
    group->control = ConnectChannel(o, "control", adapter, device, timeout);
    group->cpu = o.cpu;
  } catch (const std::exception& e) {
    return rendezvous_failed(FirstLineOf(e));
  }
  return group;
}

}  // namespace cotrain
