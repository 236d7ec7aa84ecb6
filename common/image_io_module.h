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

// Decodes an image file held in memory (`format`: its extension, "jpg")
// to 8-bit RGB as stored (grey replicated, alpha dropped): `*rgb8` holds
// width x height x 3 bytes, released with free(). An image of more than
// `max_texels` texels is refused before its pixels are read. 0 on success.
int treeray_image_decode_rgb8(const unsigned char* data, size_t size, const char* format,
                              unsigned long long max_texels, int* width, int* height,
                              unsigned char** rgb8, char* error, size_t error_size);

// A file written a block of rows at a time, top row first, where the
// format allows it (OpenEXR scanlines, JPEG rows): the writer never holds
// the whole image. `eight_bit` as treeray_image_write's srgb8. Opening
// returns null on failure, with a message in `error`.
void* treeray_image_open_rows(const char* path, int width, int height, int eight_bit, char* error,
                              size_t error_size);
// Rows [first_row, first_row + rows) from `srgb8` (an eight-bit file) or
// `linear`. 0 on success.
int treeray_image_write_rows(void* file, int first_row, int rows, const unsigned char* srgb8,
                             const float* linear, char* error, size_t error_size);
// Closes and releases `file` (also after a failure). 0 on success.
int treeray_image_close_rows(void* file, char* error, size_t error_size);

}  // extern "C"
