// check_bounds, shared by the activations' and the action models' bounds (private to the core).
#pragma once

#include <sstream>
#include <stdexcept>

#include "locomo/core/fwd.hpp"

namespace locomo {

static void check_bounds(const VecRef& lb, const VecRef& ub) {
  check_size("ub", ub.size(), lb.size());
  if (lb.hasNaN() || ub.hasNaN()) throw std::invalid_argument("bounds contain NaN");
  for (Eigen::Index i = 0; i < lb.size(); ++i)
    if (lb[i] > ub[i]) {
      std::ostringstream msg;
      msg << "lb > ub at index " << i << ": " << lb[i] << " > " << ub[i];
      throw std::invalid_argument(msg.str());
    }
}

}  // namespace locomo
