#include "common/optics.h"

#include <cmath>

namespace treeray {

std::optional<Vec3> Refract(const Vec3& d, const Vec3& n, double eta) {
  const double c = -glm::dot(d, n);
  const double k = 1 - eta * eta * (1 - c * c);
  if (k < 0) return std::nullopt;
  return glm::normalize(eta * d + (eta * c - std::sqrt(k)) * n);
}

double FresnelDielectric(double c, double eta) {
  const double k = 1 - eta * eta * (1 - c * c);
  if (k < 0) return 1.0;
  const double ct = std::sqrt(k);
  const double rs = (eta * c - ct) / (eta * c + ct);
  const double rp = (eta * ct - c) / (eta * ct + c);
  return 0.5 * (rs * rs + rp * rp);
}

SplitWeights SplitReflectTransmit(const Vec3& reflect, const Vec3& transmit, bool fresnel,
                                  double ior, bool entering, const Vec3& d, const Vec3& n) {
  SplitWeights w{reflect, Vec3(0), std::nullopt};
  if (transmit == Vec3(0)) return w;
  const double eta = entering ? 1.0 / ior : ior;
  w.refracted_dir = Refract(d, n, eta);
  if (!w.refracted_dir) {  // total internal reflection: F = 1 either way
    w.reflect = reflect + transmit;
    return w;
  }
  if (!fresnel) {
    w.transmit = transmit;
    return w;
  }
  const double f = FresnelDielectric(-glm::dot(d, n), eta);
  w.reflect = reflect + f * transmit;
  w.transmit = (1 - f) * transmit;
  return w;
}

double SrgbToLinear(double s) {
  return s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4);
}

double LinearToSrgb(double x) {
  return x <= 0.0031308 ? 12.92 * x : 1.055 * std::pow(x, 1 / 2.4) - 0.055;
}

}  // namespace treeray
