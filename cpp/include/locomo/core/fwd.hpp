// Common types and argument checks shared by every locomo module.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>

namespace locomo {

using VectorXd = Eigen::VectorXd;
using MatrixXd = Eigen::MatrixXd;
using VecRef = Eigen::Ref<const Eigen::VectorXd>;
using MatRef = Eigen::Ref<const Eigen::MatrixXd>;
using VecOut = Eigen::Ref<Eigen::VectorXd>;
using MatOut = Eigen::Ref<Eigen::MatrixXd>;

/// Which argument of a binary manifold operation a Jacobian is taken with respect to.
enum class Argument { first, second };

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
