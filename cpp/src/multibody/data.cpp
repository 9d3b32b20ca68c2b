// The data shared by a node's residuals: the workspace (its poisoning), contact forces by name.
#include <limits>

#include "locomo/multibody/data.hpp"

namespace locomo {

void WorkspaceMultibody::poison() {
  auto& d = pinocchio;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto poison_placements = [&](auto& v, std::size_t first) {
    for (std::size_t i = first; i < v.size(); ++i) {
      v[i].rotation().setConstant(nan);
      v[i].translation().setConstant(nan);
    }
  };
  auto poison_motions = [&](auto& v, std::size_t first) {
    for (std::size_t i = first; i < v.size(); ++i) v[i].toVector().setConstant(nan);
  };
  poison_placements(d.oMf, 0);
  poison_placements(d.oMi, 1);
  poison_placements(d.liMi, 1);
  poison_motions(d.v, 1);
  poison_motions(d.a, 1);
  poison_motions(d.ov, 1);
  poison_motions(d.oa, 1);
  poison_motions(d.oa_gf, 1);
  for (auto& c : d.com) c.setConstant(nan);
  for (auto& c : d.vcom) c.setConstant(nan);
  for (auto& c : d.acom) c.setConstant(nan);
  for (auto* M : {&d.J, &d.dJ, &d.dVdq, &d.dAdq, &d.dAdv}) M->setConstant(nan);
  d.Jcom.setConstant(nan);
}

ContactForceData& DataCollectorMultibody::contact(const std::string& name) const {
  std::vector<std::string> names;
  if (contacts)
    for (auto& c : *contacts) {
      if (c.name == name) return c;
      names.push_back(c.name);
    }
  throw std::invalid_argument(unknown_name_message("contact", name, names));
}

}  // namespace locomo
