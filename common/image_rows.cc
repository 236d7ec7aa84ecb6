#include "common/image_rows.h"

#include <png.h>

#include <cerrno>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/image.h"

namespace treeray {
namespace {

// "TRF64\n", "W H\n", then the doubles top to bottom (as WriteImage).
class F64Rows final : public ImageRowWriter {
 public:
  F64Rows(std::string path, int width, int height)
      : ImageRowWriter(std::move(path), width, height) {
    out_.open(path_, std::ios::binary | std::ios::trunc);
    out_ << "TRF64\n" << width_ << " " << height_ << "\n";
  }
  bool ok() const { return static_cast<bool>(out_); }

 private:
  absl::Status WriteRows(int, int rows, const Vec3* pixels) override {
    const size_t n = static_cast<size_t>(rows) * width_;
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) {
        const double v = pixels[i][c];
        out_.write(reinterpret_cast<const char*>(&v), sizeof v);
      }
    if (!out_) return absl::InternalError(absl::StrCat(path_, ": cannot write the double image"));
    return absl::OkStatus();
  }
  absl::Status Finish() override {
    out_.close();
    if (!out_) return absl::InternalError(absl::StrCat(path_, ": cannot write the double image"));
    return absl::OkStatus();
  }
  std::ofstream out_;
};

// "PF", size, scale -1 (little-endian), rows bottom to top: each row is
// put at its place in the file as it arrives.
class PfmRows final : public ImageRowWriter {
 public:
  PfmRows(std::string path, int width, int height)
      : ImageRowWriter(std::move(path), width, height) {
    out_.open(path_, std::ios::binary | std::ios::trunc);
    out_ << "PF\n" << width_ << " " << height_ << "\n-1.0\n";
    header_ = static_cast<std::streamoff>(out_.tellp());
    row_.resize(3 * static_cast<size_t>(width_));
  }
  bool ok() const { return static_cast<bool>(out_); }

 private:
  absl::Status WriteRows(int first_row, int rows, const Vec3* pixels) override {
    const std::streamoff row_bytes = static_cast<std::streamoff>(row_.size() * sizeof(float));
    for (int r = 0; r < rows; ++r) {
      const Vec3* p = pixels + static_cast<size_t>(r) * width_;
      for (int x = 0; x < width_; ++x)
        for (int c = 0; c < 3; ++c) row_[3 * x + c] = static_cast<float>(p[x][c]);
      out_.seekp(header_ + static_cast<std::streamoff>(height_ - 1 - (first_row + r)) * row_bytes);
      out_.write(reinterpret_cast<const char*>(row_.data()), row_bytes);
    }
    if (!out_) return absl::InternalError(absl::StrCat(path_, ": cannot write PFM"));
    return absl::OkStatus();
  }
  absl::Status Finish() override {
    out_.close();
    if (!out_) return absl::InternalError(absl::StrCat(path_, ": cannot write PFM"));
    return absl::OkStatus();
  }
  std::ofstream out_;
  std::streamoff header_ = 0;
  std::vector<float> row_;
};

// libpng's errors come back here instead of ending the process.
struct PngError {
  char message[256] = "";
};
void OnPngError(png_structp png, png_const_charp message) {
  auto* e = static_cast<PngError*>(png_get_error_ptr(png));
  std::snprintf(e->message, sizeof e->message, "%s", message);
  std::longjmp(png_jmpbuf(png), 1);
}
void OnPngWarning(png_structp, png_const_charp) {}

// The calls that may longjmp, with nothing in scope that has a destructor.
bool PngBegin(png_structp png, png_infop info, FILE* f, int width, int height) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_init_io(png, f);
  png_set_IHDR(png, info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height), 8,
               PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_set_sRGB_gAMA_and_cHRM(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
  png_write_info(png, info);
  return true;
}
bool PngRow(png_structp png, unsigned char* row) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_write_row(png, row);
  return true;
}
bool PngEnd(png_structp png, png_infop info) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_write_end(png, info);
  return true;
}

// 8-bit sRGB rows through libpng, top to bottom.
class PngRows final : public ImageRowWriter {
 public:
  PngRows(std::string path, int width, int height)
      : ImageRowWriter(std::move(path), width, height) {
    file_ = std::fopen(path_.c_str(), "wb");
    if (file_ == nullptr) return;
    png_ = png_create_write_struct(PNG_LIBPNG_VER_STRING, &error_, OnPngError, OnPngWarning);
    if (png_ != nullptr) info_ = png_create_info_struct(png_);
    started_ = png_ != nullptr && info_ != nullptr && PngBegin(png_, info_, file_, width_, height_);
    row_.resize(3 * static_cast<size_t>(width_));
  }
  ~PngRows() override { Release(); }
  bool ok() const { return started_; }
  std::string why() const {
    return file_ == nullptr ? std::strerror(errno) : std::string(error_.message);
  }

 private:
  absl::Status WriteRows(int, int rows, const Vec3* pixels) override {
    for (int r = 0; r < rows; ++r) {
      const Vec3* p = pixels + static_cast<size_t>(r) * width_;
      for (int x = 0; x < width_; ++x)
        for (int c = 0; c < 3; ++c) row_[3 * x + c] = EncodeSrgb8(p[x][c]);
      if (!PngRow(png_, row_.data()))
        return absl::InternalError(absl::StrCat(path_, ": cannot write PNG: ", error_.message));
    }
    return absl::OkStatus();
  }
  absl::Status Finish() override {
    const bool ended = PngEnd(png_, info_);
    const bool closed = Release();
    if (!ended || !closed)
      return absl::InternalError(absl::StrCat(path_, ": cannot write PNG: ", error_.message));
    return absl::OkStatus();
  }
  bool Release() {
    if (png_ != nullptr) png_destroy_write_struct(&png_, info_ != nullptr ? &info_ : nullptr);
    png_ = nullptr;
    info_ = nullptr;
    bool closed = true;
    if (file_ != nullptr) closed = std::fclose(file_) == 0;
    file_ = nullptr;
    return closed;
  }
  FILE* file_ = nullptr;
  png_structp png_ = nullptr;
  png_infop info_ = nullptr;
  PngError error_;
  bool started_ = false;
  std::vector<unsigned char> row_;
};

// .exr and .jpg: the image-file module's rows.
class ModuleRows final : public ImageRowWriter {
 public:
  ModuleRows(std::string path, int width, int height, std::unique_ptr<ModuleImageRows> file)
      : ImageRowWriter(std::move(path), width, height), file_(std::move(file)) {}

 private:
  absl::Status WriteRows(int first_row, int rows, const Vec3* pixels) override {
    return file_->Write(first_row, rows, pixels);
  }
  absl::Status Finish() override { return file_->Close(); }
  std::unique_ptr<ModuleImageRows> file_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<ImageRowWriter>> ImageRowWriter::Open(const std::string& path,
                                                                     int width, int height) {
  if (absl::Status st = CheckOutputPath(path); !st.ok()) return st;
  if (width < 1 || height < 1)
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": an image of ", width, "x", height, " pixels"));
  const std::string lower = absl::AsciiStrToLower(path);
  if (absl::EndsWith(lower, ".f64")) {
    auto w = std::make_unique<F64Rows>(path, width, height);
    if (!w->ok()) return absl::InternalError(absl::StrCat(path, ": cannot open for writing"));
    return w;
  }
  if (absl::EndsWith(lower, ".pfm")) {
    auto w = std::make_unique<PfmRows>(path, width, height);
    if (!w->ok()) return absl::InternalError(absl::StrCat(path, ": cannot open for writing"));
    return w;
  }
  if (absl::EndsWith(lower, ".png")) {
    auto w = std::make_unique<PngRows>(path, width, height);
    if (!w->ok()) return absl::InternalError(absl::StrCat(path, ": cannot write PNG: ", w->why()));
    return w;
  }
  auto file = ModuleImageRows::Open(path, width, height);
  if (!file.ok()) return file.status();
  return std::make_unique<ModuleRows>(path, width, height, *std::move(file));
}

absl::Status ImageRowWriter::Write(int first_row, int rows, const Vec3* pixels) {
  if (closed_ || first_row != next_row_ || rows < 0 || first_row + rows > height_)
    return absl::InternalError(absl::StrCat(path_, ": rows ", first_row, "..", first_row + rows - 1,
                                            " out of order (next ", next_row_, " of ", height_,
                                            ")"));
  next_row_ += rows;
  return WriteRows(first_row, rows, pixels);
}

absl::Status ImageRowWriter::Close() {
  if (closed_) return absl::OkStatus();
  closed_ = true;
  if (next_row_ != height_)
    return absl::InternalError(
        absl::StrCat(path_, ": ", next_row_, " of ", height_, " rows were written"));
  return Finish();
}

}  // namespace treeray
