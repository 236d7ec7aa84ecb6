// What a caller asks of a frame (size, samples, passes and tiles, and the
// callbacks that follow it) and what comes back.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "cluster/film.h"
#include "cluster/frame_stats.h"
#include "cluster/packets.h"
#include "common/image.h"

namespace treeray {

// A progressive frame's image after one of its passes.
struct PassImage {
  int pass = 0, passes = 1;  // pass counts from 1
  int samples = 0;           // per pixel so far, of spp
  int spp = 0;
  double seconds = 0;  // since the frame's start
  // The samples so far, averaged; null when the pixels went to
  // FrameRequest::on_pixels instead.
  const Image* image = nullptr;
  // After a tile (FrameRequest::tiles): which, and its pixels; tile 0 = a
  // pass's end.
  int tile = 0, tiles = 1;
  uint32_t first_pixel = 0, pixel_count = 0;
};

// Rows of a frame as they are finished (FrameRequest::on_rows).
struct ImageRows {
  int width = 0, height = 0;  // the frame's
  int first_row = 0, rows = 0;
  const Vec3* pixels = nullptr;  // rows x width, row-major, top row first
};

// Pixels of a frame as a strip of them is finished (FrameRequest::on_pixels).
struct PixelSpan {
  int width = 0, height = 0;            // the frame's
  uint64_t first_pixel = 0, count = 0;  // row-major
  const Vec3* pixels = nullptr;         // the samples so far, averaged
};

// The part of a frame one run traces: samples [sample_first, +sample_count)
// of pixels [pixel_first, +pixel_count) (row-major); counts 0 = all.
struct FrameSlice {
  int sample_first = 0, sample_count = 0;
  uint32_t pixel_first = 0, pixel_count = 0;
  // When set: the scene version the slice must find loaded (the slices of
  // one frame all trace one scene).
  uint64_t scene_version = 0;
};

struct FrameRequest {
  int width = 0, height = 0, spp = 0;  // 0 = the scene's
  RecursionMode mode = RecursionMode::kAccumulate;
  // Progressive: spp in `passes` passes over the samples, `on_pass`
  // called after each (from the frame's thread); the last pass's image is
  // the one-pass frame's bit for bit (exact pixel sums). 1 = one pass.
  int passes = 1;
  std::function<void(const PassImage&)> on_pass;
  // Each pass in `tiles` strips of rows, run one after another: each
  // tile's pixels reach `on_tile` (with the image so far) as it ends.
  int tiles = 1;
  std::function<void(const PassImage&)> on_tile;
  // Set: the pixels of a progressive or tiled frame go here, a strip of
  // about kStripPixels at a time as it ends, before the on_tile or on_pass
  // that covers them. Neither the coordinator nor a node then holds a whole
  // frame (the sums of the passes so far wait in a temporary file,
  // coordinator/pass_sums.h); the result's image keeps only its size and
  // PassImage::image is null.
  std::function<void(const PixelSpan&)> on_pixels;
  // A one-pass frame's pixels as they are finished, a strip of rows at a
  // time from the top: the frame is traced in strips of about
  // kStripPixels, and neither the coordinator nor a node holds a whole
  // frame's sums or pixels; the result's image then keeps only its size.
  // An error ends the frame. Not with passes or tiles.
  std::function<absl::Status(const ImageRows&)> on_rows;
  // Called from the frame's thread at each poll.
  std::function<void(uint64_t pixels_issued, uint64_t pixels_total, uint64_t rays_traced)> progress;
  // Asked at each poll: true ends the frame (the client went away).
  std::function<bool()> cancelled;
  // What the frame survived, as it happens (a lost node, its refill).
  std::function<void(const std::string&)> event;
  absl::Duration wait_for_node = absl::ZeroDuration();  // 0 = the coordinator's
  // After the frame: its per-slot CPU weighs the boundaries, and the scene
  // is placed again by them when that spreads the work enough better
  // (PlacementDriver::BalanceWork). Frames after it then trace faster;
  // none traces differently.
  bool balance_work = false;
};

// Pixels per strip of a frame whose rows stream (FrameRequest::on_rows):
// a strip's exact sums take 64 bytes a pixel where they are held.
inline constexpr uint32_t kStripPixels = uint32_t{1} << 18;

// What work-aware balancing did before a frame
// (RenderOptions::balance_rounds): probe frames traced, how many of them
// placed again or dealt the primaries anew, their seconds, and the first
// probe's modelled speedup (the placement by counts, even dealing).
struct BalanceReport {
  int probes = 0;
  int placements = 0;
  double seconds = 0;
  double first_speedup = 0;
};

struct FrameResult {
  Image image;  // empty (its size kept) when the rows went to on_rows
  FrameStats stats;
  // The frame's exact pixel sums (passes add them up).
  std::shared_ptr<const Film> sums;
  // balance_work placed the scene again after this frame, or dealt the
  // next frames' primaries anew.
  bool placed_by_work = false;
  BalanceReport balance;
};

}  // namespace treeray
