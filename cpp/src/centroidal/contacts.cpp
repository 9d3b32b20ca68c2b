// The contacts of a centroidal phase.
#include "locomo/centroidal/contacts.hpp"

#include <Eigen/LU>

namespace locomo {

CentroidalContact::CentroidalContact(std::string frame_, const std::string& kind, const MatRef& R, const VecRef& p)
    : frame(std::move(frame_)) {
  if (frame.empty()) throw std::invalid_argument("contact frame is empty");
  if (kind == "3d") dim = 3;
  else if (kind == "6d") dim = 6;
  else throw std::invalid_argument("contact '" + frame + "': kind must be '3d' or '6d', got '" + kind + "'");
  if (R.rows() != 3 || R.cols() != 3)
    throw std::invalid_argument("contact '" + frame + "': rotation has shape " + std::to_string(R.rows()) + "×" +
                                std::to_string(R.cols()) + ", expected 3×3");
  check_finite("contact '" + frame + "': rotation", R);
  check_vector("contact '" + frame + "': position", p, 3);
  rotation = R;
  position = p;
  if ((rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).lpNorm<Eigen::Infinity>() > 1e-6 ||
      std::abs(rotation.determinant() - 1.) > 1e-6)
    throw std::invalid_argument("contact '" + frame + "': rotation is not a rotation (RᵀR = I, det R = 1 to 1e-6)");
}

CentroidalContactSet::CentroidalContactSet(std::vector<CentroidalContact> contacts) : contacts_(std::move(contacts)) {
  for (std::size_t i = 0; i < contacts_.size(); ++i) {
    for (std::size_t j = 0; j < i; ++j)
      if (contacts_[j].frame == contacts_[i].frame)
        throw std::invalid_argument("contact '" + contacts_[i].frame + "' appears twice in the contact set");
    offsets_.push_back(nu_);
    nu_ += contacts_[i].dim;
  }
}

std::size_t CentroidalContactSet::index(const std::string& frame) const {
  for (std::size_t i = 0; i < contacts_.size(); ++i)
    if (contacts_[i].frame == frame) return i;
  std::string known;
  for (const auto& c : contacts_) known += (known.empty() ? "" : ", ") + c.frame;
  throw std::invalid_argument("unknown contact frame '" + frame + "' (contacts of this set: " +
                              (known.empty() ? "none" : known) + ")");
}

std::vector<std::string> CentroidalContactSet::frames() const {
  std::vector<std::string> out;
  for (const auto& c : contacts_) out.push_back(c.frame);
  return out;
}

}  // namespace locomo
