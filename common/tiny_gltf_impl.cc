// tinygltf's code, compiled here once (Debian's README for libtinygltf-dev
// gives this route beside its shared library, whose struct layout did not
// match its header in this build). Images are neither read nor decoded:
// no texture is used yet, so stb is not needed (the TINYGLTF_NO_* macros
// are the library's compile definitions: every file that includes the
// header must see the same ones).
#define TINYGLTF_IMPLEMENTATION
#include <tiny_gltf.h>
