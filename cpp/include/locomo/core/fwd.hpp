// Common types and argument checks shared by every locomo module.
#pragma once

#include <Eigen/Core>
#include <atomic>
#include <cstdint>
#include <cmath>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace locomo {

using VectorXd = Eigen::VectorXd;
using MatrixXd = Eigen::MatrixXd;
using VecRef = Eigen::Ref<const Eigen::VectorXd>;
using MatRef = Eigen::Ref<const Eigen::MatrixXd>;
using VecOut = Eigen::Ref<Eigen::VectorXd>;
using MatOut = Eigen::Ref<Eigen::MatrixXd>;

/// Which argument of a binary manifold operation a Jacobian is taken with respect to.
enum class Argument { first, second };

/// How many solves use an object that may change between solves (cost sums, references, bounds,
/// contact sets): its mutators throw std::runtime_error while a solve holds it (ShootingProblem::Lock).
class UseCount {
 public:
  UseCount() = default;
  UseCount(const UseCount&) {}
  UseCount& operator=(const UseCount&) { return *this; }
  void acquire() const { count_.fetch_add(1, std::memory_order_acq_rel); }
  void release() const { count_.fetch_sub(1, std::memory_order_acq_rel); }
  void check_unused(std::string_view what) const {
    if (count_.load(std::memory_order_acquire) != 0)
      throw std::runtime_error("can't " + std::string(what) + " while a solve uses it");
  }

 private:
  mutable std::atomic<int> count_{0};
};

/// A process-wide unique number per object; a copy gets a new one. Models carry one and their data the
/// model's, so a data object can be checked against the model it is passed to (ActionModel::owns).
struct ObjectId {
  ObjectId() : value(next()) {}
  ObjectId(const ObjectId&) : value(next()) {}
  ObjectId& operator=(const ObjectId&) { return *this; }
  std::uint64_t value;

 private:
  static std::uint64_t next() {
    static std::atomic<std::uint64_t> counter{0};
    return ++counter;
  }
};

/// Names are string_views so that checks that pass never allocate.
/// Throw std::invalid_argument naming the quantity, the expected and the actual size.
inline void check_size(std::string_view name, Eigen::Index actual, Eigen::Index expected) {
  if (actual != expected) {
    std::ostringstream msg;
    msg << name << " has size " << actual << ", expected " << expected;
    throw std::invalid_argument(msg.str());
  }
}

/// Throw std::invalid_argument if a vector holds NaN or inf.
inline void check_finite(std::string_view name, const Eigen::Ref<const Eigen::MatrixXd>& value) {
  if (!value.allFinite()) throw std::invalid_argument(std::string(name) + " contains NaN or inf");
}

/// Fast path of check_vector (no message built): right size and finite.
inline bool is_valid_vector(const VecRef& value, Eigen::Index expected) {
  return value.size() == expected && value.allFinite();
}

inline void check_vector(std::string_view name, const VecRef& value, Eigen::Index expected) {
  check_size(name, value.size(), expected);
  check_finite(name, value);
}

}  // namespace locomo
