// A frame's image size, camera, render settings and recursion mode, and
// the slice of its samples and pixels one run traces.
#pragma once

#include <cstdint>

#include "cluster/packets.h"
#include "common/camera.h"
#include "common/scene.h"

namespace treeray {

struct FrameSettings {
  ImageSize image;
  CameraSpec camera;
  RenderSettings render;
  RecursionMode mode = RecursionMode::kAccumulate;
  // The samples of [0, render.spp) traced: [sample_first, sample_first +
  // sample_count); sample_count 0 = all. Each sample is a function of the
  // pixel and its index alone, and pixel sums are exact, so passes over
  // the samples add up to the one-pass frame bit for bit.
  int sample_first = 0;
  int sample_count = 0;
  int first_sample() const { return sample_count > 0 ? sample_first : 0; }
  int end_sample() const { return sample_count > 0 ? sample_first + sample_count : render.spp; }
  // The pixels traced, by row-major index, the same way: [pixel_first,
  // pixel_first + pixel_count); pixel_count 0 = all.
  uint32_t pixel_first = 0;
  uint32_t pixel_count = 0;
  uint64_t pixels() const {
    return static_cast<uint64_t>(image.width) * static_cast<uint64_t>(image.height);
  }
  uint64_t first_pixel() const { return pixel_count > 0 ? pixel_first : 0; }
  uint64_t end_pixel() const {
    return pixel_count > 0 ? uint64_t{pixel_first} + pixel_count : pixels();
  }
};

}  // namespace treeray
