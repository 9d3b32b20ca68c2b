// Common types and argument checks shared by every locomo module.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>

namespace locomo {

using VectorXd = Eigen::VectorXd;
using MatrixXd = Eigen::MatrixXd;
using VecRef = Eigen::Ref<const Eigen::VectorXd>;
using MatRef = Eigen::Ref<const Eigen::MatrixXd>;
using VecOut = Eigen::Ref<Eigen::VectorXd>;
using MatOut = Eigen::Ref<Eigen::MatrixXd>;

/// Which argument of a binary manifold operation a Jacobian is taken with respect to.
enum class Argument { first, second };

/// Throw std::invalid_argument naming the quantity, the expected and the actual size.
inline void check_size(const std::string& name, Eigen::Index actual, Eigen::Index expected) {
  if (actual != expected) {
    std::ostringstream msg;
    msg << name << " has size " << actual << ", expected " << expected;
    throw std::invalid_argument(msg.str());
  }
}

/// Throw std::invalid_argument if a vector holds NaN or inf.
inline void check_finite(const std::string& name, const Eigen::Ref<const Eigen::MatrixXd>& value) {
  if (!value.allFinite()) throw std::invalid_argument(name + " contains NaN or inf");
}

inline void check_vector(const std::string& name, const VecRef& value, Eigen::Index expected) {
  check_size(name, value.size(), expected);
  check_finite(name, value);
}

}  // namespace locomo
