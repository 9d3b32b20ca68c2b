// The data shared by a node's residuals: contact forces by name.
#include "locomo/multibody/data.hpp"

namespace locomo {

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
