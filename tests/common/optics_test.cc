#include "common/optics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "common/image.h"

namespace treeray {
namespace {

TEST(Optics, ReflectMirrorsAboutNormal) {
  const Vec3 d = glm::normalize(Vec3(1, -1, 0));
  const Vec3 r = Reflect(d, Vec3(0, 1, 0));
  EXPECT_NEAR(r.x, d.x, 1e-15);
  EXPECT_NEAR(r.y, -d.y, 1e-15);
}

TEST(Optics, SnellsLaw) {
  const double theta_i = 0.6, eta = 1 / 1.5;
  const Vec3 d(std::sin(theta_i), -std::cos(theta_i), 0);
  auto t = Refract(d, Vec3(0, 1, 0), eta);
  ASSERT_TRUE(t);
  const double sin_t = t->x;
  EXPECT_NEAR(sin_t, eta * std::sin(theta_i), 1e-12);
  EXPECT_NEAR(glm::length(*t), 1, 1e-12);
  EXPECT_LT(t->y, 0);
}

TEST(Optics, NormalIncidenceGoesStraight) {
  auto t = Refract(Vec3(0, -1, 0), Vec3(0, 1, 0), 1 / 1.5);
  ASSERT_TRUE(t);
  EXPECT_NEAR(t->y, -1, 1e-15);
}

TEST(Optics, TotalInternalReflection) {
  // Leaving glass (eta = 1.5) beyond the critical angle asin(1/1.5) = 41.8 deg.
  const double theta = 0.8;  // 45.8 deg
  const Vec3 d(std::sin(theta), -std::cos(theta), 0);
  EXPECT_FALSE(Refract(d, Vec3(0, 1, 0), 1.5));
  EXPECT_DOUBLE_EQ(FresnelDielectric(std::cos(theta), 1.5), 1.0);
  // Just below the critical angle it still refracts.
  const double below = std::asin(1 / 1.5) - 1e-6;
  EXPECT_TRUE(Refract(Vec3(std::sin(below), -std::cos(below), 0), Vec3(0, 1, 0), 1.5));
}

TEST(Optics, FresnelAtNormalIncidence) {
  const double f = FresnelDielectric(1.0, 1 / 1.5);
  EXPECT_NEAR(f, std::pow((1.5 - 1) / (1.5 + 1), 2), 1e-12);  // 0.04
  // Symmetric from the other side.
  EXPECT_NEAR(FresnelDielectric(1.0, 1.5), f, 1e-12);
  // Grazing incidence reflects everything.
  EXPECT_NEAR(FresnelDielectric(1e-9, 1 / 1.5), 1.0, 1e-6);
}

TEST(Optics, SplitWithFresnelConservesWeight) {
  const Vec3 d = glm::normalize(Vec3(0.3, -1, 0));
  SplitWeights w = SplitReflectTransmit(Vec3(0), Vec3(1), true, 1.5, true, d, Vec3(0, 1, 0));
  ASSERT_TRUE(w.refracted_dir);
  EXPECT_NEAR(w.reflect.x + w.transmit.x, 1.0, 1e-12);
  EXPECT_GT(w.reflect.x, 0.03);
}

TEST(Optics, SplitTirWithoutFresnelMovesColouredTransmitToReflect) {
  const double theta = 0.9;
  const Vec3 d(std::sin(theta), -std::cos(theta), 0);
  SplitWeights w =
      SplitReflectTransmit(Vec3(0.1), Vec3(0.5, 0.6, 0.7), false, 1.5, false, d, Vec3(0, 1, 0));
  EXPECT_FALSE(w.refracted_dir);
  EXPECT_EQ(w.transmit, Vec3(0));
  EXPECT_NEAR(w.reflect.z, 0.8, 1e-15);
}

TEST(Optics, SrgbEncoding) {
  EXPECT_EQ(EncodeSrgb8(0.0), 0);
  EXPECT_EQ(EncodeSrgb8(1.0), 255);
  EXPECT_EQ(EncodeSrgb8(7.5), 255);  // clamped
  EXPECT_EQ(EncodeSrgb8(-1.0), 0);   // clamped
  EXPECT_EQ(EncodeSrgb8(0.5), 188);  // 255 * (1.055 * 0.5^(1/2.4) - 0.055) = 187.5
  EXPECT_EQ(EncodeSrgb8(0.002), 7);  // linear segment: 255 * 12.92 * 0.002 = 6.59
  EXPECT_NEAR(LinearToSrgb(0.0031308), 0.04045, 1e-5);  // the two pieces meet
}

// The step table gives the formula's code everywhere: seeded random values
// over [0, 1] and on a log scale, and the doubles around every step.
TEST(Optics, SrgbStepTableEqualsTheFormula) {
  std::mt19937_64 rng(20261217);
  std::uniform_real_distribution<double> unit(0, 1), exponent(-30, 0);
  for (int i = 0; i < 200000; ++i) {
    const double a = unit(rng), b = std::pow(10.0, exponent(rng));
    ASSERT_EQ(EncodeSrgb8(a), EncodeSrgb8ByFormula(a)) << a;
    ASSERT_EQ(EncodeSrgb8(b), EncodeSrgb8ByFormula(b)) << b;
  }
  int steps = 0;
  for (double x = 0; x < 1;) {  // walk the codes: each step found and checked either side
    const int code = EncodeSrgb8ByFormula(x);
    double lo = x, hi = 1;
    while (true) {
      const double mid = lo + (hi - lo) / 2;
      if (mid <= lo || mid >= hi) break;
      (EncodeSrgb8ByFormula(mid) > code ? hi : lo) = mid;
    }
    for (double y : {lo, hi, std::nextafter(lo, 0.0), std::nextafter(hi, 2.0)})
      ASSERT_EQ(EncodeSrgb8(y), EncodeSrgb8ByFormula(y)) << y;
    ++steps;
    x = hi;
    if (EncodeSrgb8ByFormula(x) == 255) break;
  }
  EXPECT_EQ(steps, 255);
}

}  // namespace
}  // namespace treeray
