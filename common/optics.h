// The optics of SCENE_FORMAT.md's Whitted model as pure functions:
// reflection, Snell refraction with total internal reflection, dielectric
// Fresnel, and the split of reflect/transmit weights they give.
#pragma once

#include <optional>

#include "common/geometry.h"

namespace treeray {

inline Vec3 Reflect(const Vec3& d, const Vec3& n) { return d - 2 * glm::dot(d, n) * n; }

// Refracted direction for unit d through normal n (on the viewer's side,
// c = -d.n > 0) with eta = n_from / n_to; nullopt under total internal
// reflection.
std::optional<Vec3> Refract(const Vec3& d, const Vec3& n, double eta);

// Unpolarised dielectric Fresnel reflectance for cosine c = -d.n and
// eta = n_from / n_to; 1 under total internal reflection.
double FresnelDielectric(double c, double eta);

struct SplitWeights {
  Vec3 reflect;   // reflect'
  Vec3 transmit;  // transmit' (zero under total internal reflection)
  std::optional<Vec3> refracted_dir;
};
// reflect' and transmit' for a material at a hit (SCENE_FORMAT.md
// "Refraction" and "fresnel").
SplitWeights SplitReflectTransmit(const Vec3& reflect, const Vec3& transmit, bool fresnel,
                                  double ior, bool entering, const Vec3& d, const Vec3& n);

// sRGB transfer of a linear value in [0, 1].
double LinearToSrgb(double x);
// The sRGB decoding: an encoded value in [0, 1] to linear.
double SrgbToLinear(double s);

}  // namespace treeray
