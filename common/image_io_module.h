// The C interface of the image-file module (libtreeray_image_io.so): the
// only code that links OpenImageIO, whose 300-odd shared libraries take
// the dynamic loader most of a second to bind. common/image.cc loads it
// on first use (or ahead, on a thread: PreloadImageIo), so that a process
// that writes no image never pays for it.
#pragma once

#include <cstddef>

extern "C" {

// Writes a w x h RGB image to `path` (format from its extension): from
// `srgb8` (bytes, already sRGB-encoded) or from `linear` (floats), exactly
// one of them non-null. 0 on success; else a message in `error`.
int treeray_image_write(const char* path, int width, int height, const unsigned char* srgb8,
                        const float* linear, char* error, size_t error_size);

// Reads `path`: on success (0) `*pixels` holds width x height x channels
// floats (release with treeray_image_free) and `*eight_bit` says whether
// the file stored 8-bit values (then sRGB-encoded, in [0, 1]).
int treeray_image_read(const char* path, int* width, int* height, int* channels, int* eight_bit,
                       float** pixels, char* error, size_t error_size);
void treeray_image_free(float* pixels);

}  // extern "C"
