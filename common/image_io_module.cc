// OpenImageIO behind the C interface of common/image_io_module.h. OIIO
// 2.4's headers break protobuf 3.21's in one translation unit; here they
// are alone.
#include "common/image_io_module.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>

namespace {

int Fail(const std::string& message, char* error, size_t error_size) {
  if (error != nullptr && error_size > 0) {
    std::strncpy(error, message.c_str(), error_size - 1);
    error[error_size - 1] = '\0';
  }
  return 1;
}

// What every file of ours says of itself: RGB, eight-bit sRGB or float.
OIIO::ImageSpec Spec(int width, int height, bool eight_bit) {
  OIIO::ImageSpec spec(width, height, 3, eight_bit ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::FLOAT);
  if (eight_bit)
    spec.attribute("oiio:ColorSpace", "sRGB");
  else
    spec.channelnames = {"R", "G", "B"};
  return spec;
}

}  // namespace

extern "C" {

__attribute__((visibility("default"))) int treeray_image_write(const char* path, int width,
                                                               int height,
                                                               const unsigned char* srgb8,
                                                               const float* linear, char* error,
                                                               size_t error_size) {
  auto out = OIIO::ImageOutput::create(path);
  if (!out) return Fail(OIIO::geterror(), error, error_size);
  const OIIO::TypeDesc type = srgb8 != nullptr ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::FLOAT;
  const OIIO::ImageSpec spec = Spec(width, height, srgb8 != nullptr);
  const void* data =
      srgb8 != nullptr ? static_cast<const void*>(srgb8) : static_cast<const void*>(linear);
  if (!out->open(path, spec) || !out->write_image(type, data))
    return Fail(out->geterror(), error, error_size);
  if (!out->close()) return Fail(out->geterror(), error, error_size);
  return 0;
}

__attribute__((visibility("default"))) int treeray_image_read(const char* path, int* width,
                                                              int* height, int* channels,
                                                              int* eight_bit, float** pixels,
                                                              char* error, size_t error_size) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) return Fail(OIIO::geterror(), error, error_size);
  const OIIO::ImageSpec& spec = in->spec();
  const size_t count = static_cast<size_t>(spec.width) * spec.height * spec.nchannels;
  float* buf = static_cast<float*>(std::malloc(count * sizeof(float) + 1));
  if (buf == nullptr) return Fail("out of memory", error, error_size);
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, buf)) {
    std::free(buf);
    return Fail(in->geterror(), error, error_size);
  }
  *width = spec.width;
  *height = spec.height;
  *channels = spec.nchannels;
  *eight_bit = spec.format == OIIO::TypeDesc::UINT8 ? 1 : 0;
  *pixels = buf;
  return 0;
}

__attribute__((visibility("default"))) void treeray_image_free(float* pixels) { std::free(pixels); }

__attribute__((visibility("default"))) int treeray_image_decode_rgb8(
    const unsigned char* data, size_t size, const char* format, unsigned long long max_texels,
    int* width, int* height, unsigned char** rgb8, char* error, size_t error_size) {
  OIIO::Filesystem::IOMemReader reader(const_cast<unsigned char*>(data), size);
  auto in = OIIO::ImageInput::open(std::string("texture.") + format, nullptr, &reader);
  if (!in) return Fail(OIIO::geterror(), error, error_size);
  const OIIO::ImageSpec& spec = in->spec();
  if (spec.width < 1 || spec.height < 1 || spec.nchannels < 1 ||
      static_cast<unsigned long long>(spec.width) * static_cast<unsigned long long>(spec.height) >
          max_texels)
    return Fail(std::to_string(spec.width) + " x " + std::to_string(spec.height) +
                    " texels: more than the " + std::to_string(max_texels) + " a texture may have",
                error, error_size);
  const size_t texels = static_cast<size_t>(spec.width) * static_cast<size_t>(spec.height);
  const int nc = spec.nchannels;
  std::unique_ptr<unsigned char[]> all(new (std::nothrow) unsigned char[texels * nc]);
  auto* out = static_cast<unsigned char*>(std::malloc(texels * 3 + 1));
  if (!all || out == nullptr) {
    std::free(out);
    return Fail("out of memory", error, error_size);
  }
  if (!in->read_image(0, 0, 0, nc, OIIO::TypeDesc::UINT8, all.get())) {
    std::free(out);
    return Fail(in->geterror(), error, error_size);
  }
  for (size_t i = 0; i < texels; ++i)
    for (int c = 0; c < 3; ++c) out[3 * i + c] = all[i * nc + (nc >= 3 ? c : 0)];
  *width = spec.width;
  *height = spec.height;
  *rgb8 = out;
  return 0;
}

__attribute__((visibility("default"))) void* treeray_image_open_rows(const char* path, int width,
                                                                     int height, int eight_bit,
                                                                     char* error,
                                                                     size_t error_size) {
  auto out = OIIO::ImageOutput::create(path);
  if (!out) {
    Fail(OIIO::geterror(), error, error_size);
    return nullptr;
  }
  OIIO::ImageSpec spec = Spec(width, height, eight_bit != 0);
  if (!out->open(path, spec)) {
    Fail(out->geterror(), error, error_size);
    return nullptr;
  }
  return out.release();
}

__attribute__((visibility("default"))) int treeray_image_write_rows(
    void* file, int first_row, int rows, const unsigned char* srgb8, const float* linear,
    char* error, size_t error_size) {
  auto* out = static_cast<OIIO::ImageOutput*>(file);
  const OIIO::TypeDesc type = srgb8 != nullptr ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::FLOAT;
  const void* data =
      srgb8 != nullptr ? static_cast<const void*>(srgb8) : static_cast<const void*>(linear);
  if (!out->write_scanlines(first_row, first_row + rows, 0, type, data))
    return Fail(out->geterror(), error, error_size);
  return 0;
}

__attribute__((visibility("default"))) int treeray_image_close_rows(void* file, char* error,
                                                                    size_t error_size) {
  std::unique_ptr<OIIO::ImageOutput> out(static_cast<OIIO::ImageOutput*>(file));
  if (!out->close()) return Fail(out->geterror(), error, error_size);
  return 0;
}

}  // extern "C"
