// An image file written row by row as a frame's strips arrive, so that
// the writer holds no whole frame where the format allows: .f64 and .pfm
// (each row put where it goes in the file; PFM stores rows bottom up),
// .png (libpng's rows, top down), .exr and .jpg (the image-file module's
// scanlines, top down).
// The pixels written are those WriteImage (common/image.h) writes.
#pragma once

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geometry.h"

namespace treeray {

class ImageRowWriter {
 public:
  // Fails for a path CheckOutputPath refuses or a file that cannot be made.
  static absl::StatusOr<std::unique_ptr<ImageRowWriter>> Open(const std::string& path, int width,
                                                              int height);
  virtual ~ImageRowWriter() = default;

  int width() const { return width_; }
  int height() const { return height_; }
  // Rows [first_row, first_row + rows), row-major, top row first; rows
  // come in order, each once.
  absl::Status Write(int first_row, int rows, const Vec3* pixels);
  // After the last row: fails unless every row came.
  absl::Status Close();

 protected:
  ImageRowWriter(std::string path, int width, int height)
      : path_(std::move(path)), width_(width), height_(height) {}
  virtual absl::Status WriteRows(int first_row, int rows, const Vec3* pixels) = 0;
  virtual absl::Status Finish() = 0;

  const std::string path_;
  const int width_, height_;

 private:
  int next_row_ = 0;
  bool closed_ = false;
};

}  // namespace treeray
