// Visitors over VisitFields lists: YAML loading with validation, YAML dumping, key listing.
// Internal to common/config and its tests.
#pragma once

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <set>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

#include "common/config/config.h"

namespace cotrain {

std::string FormatNumber(double v);

// Cross-component checks of sections added after the environment (defined in components.cc).
Status ValidateComponents(const Config& c);

// RLlib's current names of keys that the config spells as RLlib's older API did (ppo and its
// per-agent sections), accepted as the same key: {key, alias}.
inline constexpr const char* kRllibAliases[][2] = {{"lambda", "lambda_"},
                                                   {"num_sgd_iter", "num_epochs"},
                                                   {"sgd_minibatch_size", "minibatch_size"}};

// The alias of `key`, or nullptr.
inline const char* RllibAliasOf(const std::string& key) {
  for (const auto& a : kRllibAliases) {
    if (key == a[0]) return a[1];
  }
  return nullptr;
}

// The key that `name` is an alias of, or `name` itself.
inline std::string CanonicalKey(const std::string& name) {
  for (const auto& a : kRllibAliases) {
    if (name == a[1]) return a[0];
  }
  return name;
}

class YamlLoader {
 public:
  YamlLoader(const YAML::Node& node, std::string prefix)
      : node_(node), prefix_(std::move(prefix)) {}

  template <class T>
  void operator()(const char* key, T& value, Bounds bounds, const char* /*help*/) {
    seen_.insert(key);
    const char* alias = RllibAliasOf(key);
    if (alias != nullptr) seen_.insert(alias);
    if (!status_.ok()) return;
    YAML::Node n = node_[key];
    std::string full = prefix_ + key;
    if (alias != nullptr && node_[alias].IsDefined()) {
      if (n.IsDefined()) {
        status_ = InvalidArgument("keys '" + full + "' and '" + prefix_ + alias +
                                  "' (RLlib's name for it) are both set: keep one");
        return;
      }
      n = node_[alias];
      full = prefix_ + alias;  // errors name the key the file has
    }
    if (!n.IsDefined()) return;  // keep the default
    Status st = Parse(n, full, &value);
    if (st.ok()) st = Check(full, value, bounds);
    if (!st.ok()) status_ = st;
  }

  template <class S>
  void Section(const char* key, S& sub) {
    seen_.insert(key);
    if (!status_.ok()) return;
    const YAML::Node n = node_[key];
    if (!n.IsDefined() || n.IsNull()) return;
    const std::string full = prefix_ + key;
    if (!n.IsMap()) {
      status_ = InvalidArgument("key '" + full + "' must be a mapping, got '" + Scalar(n) + "'");
      return;
    }
    YamlLoader child(n, full + ".");
    VisitFields(sub, child);
    child.CheckUnknownKeys();
    if (!child.status().ok()) status_ = child.status();
  }

  void CheckUnknownKeys() {
    if (!status_.ok()) return;
    for (auto it = node_.begin(); it != node_.end(); ++it) {
      if (!it->first.IsScalar()) {  // e.g. "? {a: 1}": a mapping used as a key
        status_ =
            InvalidArgument("a key under '" + (prefix_.empty() ? std::string("<top>") : prefix_) +
                            "' is not a plain name");
        return;
      }
      const std::string k = it->first.Scalar();
      if (!seen_.count(k)) {
        status_ = InvalidArgument("unknown key '" + prefix_ + k + "'");
        return;
      }
    }
  }

  const Status& status() const { return status_; }

 private:
  static std::string Scalar(const YAML::Node& n) {
    if (n.IsScalar()) return n.Scalar();
    if (n.IsSequence()) return "<a sequence>";
    if (n.IsMap()) return "<a mapping>";
    return "<null>";
  }

  static Status TypeError(const std::string& key, const std::string& want, const YAML::Node& n) {
    return InvalidArgument("key '" + key + "' expects " + want + ", got '" + Scalar(n) + "'");
  }

  static Status Parse(const YAML::Node& n, const std::string& key, double* out) {
    if (!n.IsScalar()) return TypeError(key, "a number", n);
    try {
      *out = n.as<double>();
    } catch (const YAML::Exception&) {
      return TypeError(key, "a number", n);
    }
    if (!std::isfinite(*out)) return TypeError(key, "a finite number", n);
    return OkStatus();
  }

  template <class I>
  requires std::is_integral_v<I> &&(!std::is_same_v<I, bool>)static Status
      Parse(const YAML::Node& n, const std::string& key, I* out) {
    if (!n.IsScalar()) return TypeError(key, "an integer", n);
    try {
      // Parse wide first so that "1.5" or "1e3" is a type error, not a silent truncation.
      const std::string& s = n.Scalar();
      size_t pos = 0;
      const long long v = std::stoll(s, &pos);
      if (pos != s.size()) return TypeError(key, "an integer", n);
      // Compared as long double: a negative value against an unsigned maximum, or the reverse,
      // must not wrap around (a negative count was once "not in the type's range").
      const long double lv = static_cast<long double>(v);
      if (lv < static_cast<long double>(std::numeric_limits<I>::min()) ||
          lv > static_cast<long double>(std::numeric_limits<I>::max())) {
        return TypeError(key,
                         ("an integer from " + std::to_string(std::numeric_limits<I>::min()) +
                          " to " + std::to_string(std::numeric_limits<I>::max()))
                             .c_str(),
                         n);
      }
      *out = static_cast<I>(v);
    } catch (const std::exception&) {
      return TypeError(key, "an integer", n);
    }
    return OkStatus();
  }

  static Status Parse(const YAML::Node& n, const std::string& key, bool* out) {
    if (!n.IsScalar()) return TypeError(key, "true or false", n);
    try {
      *out = n.as<bool>();
    } catch (const YAML::Exception&) {
      return TypeError(key, "true or false", n);
    }
    return OkStatus();
  }

  static Status Parse(const YAML::Node& n, const std::string& key, std::string* out) {
    if (!n.IsScalar()) return TypeError(key, "a string", n);
    *out = n.Scalar();
    return OkStatus();
  }

  static Status Parse(const YAML::Node& n, const std::string& key, std::vector<int>* out) {
    if (!n.IsSequence()) return TypeError(key, "a list of integers", n);
    std::vector<int> v;
    for (size_t i = 0; i < n.size(); ++i) {
      int x = 0;
      Status st = Parse(n[i], key + "[" + std::to_string(i) + "]", &x);
      if (!st.ok()) return st;
      v.push_back(x);
    }
    *out = std::move(v);
    return OkStatus();
  }

  static Status Parse(const YAML::Node& n, const std::string& key, std::vector<std::string>* out) {
    if (!n.IsSequence()) return TypeError(key, "a list of strings", n);
    std::vector<std::string> v;
    for (size_t i = 0; i < n.size(); ++i) {
      std::string x;
      Status st = Parse(n[i], key + "[" + std::to_string(i) + "]", &x);
      if (!st.ok()) return st;
      v.push_back(std::move(x));
    }
    *out = std::move(v);
    return OkStatus();
  }

  template <class T>
  static Status Check(const std::string& key, const T& value, const Bounds& b) {
    if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
      if (!b.Contains(static_cast<double>(value))) {
        return InvalidArgument("key '" + key + "' = " + FormatNumber(static_cast<double>(value)) +
                               " is out of range: it must be " + b.InWords());
      }
    } else if constexpr (std::is_same_v<T, std::vector<int>>) {
      for (size_t i = 0; i < value.size(); ++i) {
        if (!b.Contains(value[i])) {
          return InvalidArgument("key '" + key + "[" + std::to_string(i) +
                                 "]' = " + std::to_string(value[i]) +
                                 " is out of range: it must be " + b.InWords());
        }
      }
    }
    return OkStatus();
  }

  YAML::Node node_;
  std::string prefix_;
  std::set<std::string> seen_;
  Status status_;
};

class YamlDumper {
 public:
  explicit YamlDumper(YAML::Emitter& out) : out_(out) {}

  template <class T>
  void operator()(const char* key, T& value, Bounds, const char* /*help*/) {
    out_ << YAML::Key << key << YAML::Value;
    if constexpr (std::is_same_v<T, std::vector<int>> ||
                  std::is_same_v<T, std::vector<std::string>>) {
      out_ << YAML::Flow << YAML::BeginSeq;
      for (const auto& x : value) out_ << x;
      out_ << YAML::EndSeq;
    } else {
      out_ << value;
    }
  }

  template <class S>
  void Section(const char* key, S& sub) {
    out_ << YAML::Key << key << YAML::Value << YAML::BeginMap;
    VisitFields(sub, *this);
    out_ << YAML::EndMap;
  }

 private:
  YAML::Emitter& out_;
};

// Lists every key as its dotted path ("env.observer.speed").
class KeyLister {
 public:
  template <class T>
  void operator()(const char* key, T&, Bounds, const char*) {
    keys.push_back(prefix_ + key);
  }
  template <class S>
  void Section(const char* key, S& sub) {
    const std::string saved = prefix_;
    prefix_ += std::string(key) + ".";
    VisitFields(sub, *this);
    prefix_ = saved;
  }
  std::vector<std::string> keys;

 private:
  std::string prefix_;
};

}  // namespace cotrain
