cmake_minimum_required(VERSION 3.25)
project(treeray VERSION 0.1 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
# Hits are decided in double by arithmetic whose rounding is part of the
# contract (the watertight triangle test relies on fl(ab - cd) = -fl(cd - ab)):
# no fused multiply-adds that would round some products and not others.
add_compile_options(-ffp-contract=off)

option(TREERAY_WERROR "Treat compiler warnings as errors (on in CI)" OFF)
add_library(treeray_warnings INTERFACE)
target_compile_options(treeray_warnings INTERFACE -Wall -Wextra -Wpedantic
  $<$<BOOL:${TREERAY_WERROR}>:-Werror>)

find_package(Threads REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(glm CONFIG REQUIRED)
find_package(embree 3 CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(assimp CONFIG REQUIRED)
find_package(tinyobjloader CONFIG REQUIRED)
# tinygltf: its header only (common/tiny_gltf_impl.cc compiles its code).
find_path(TINYGLTF_INCLUDE_DIR tiny_gltf.h REQUIRED)
# civetweb (the /metrics endpoints and the coordinator's web view): its
# CMake package in Debian 12 names a civetweb executable the -dev package
# does not ship, so the header and library are found directly.
find_path(CIVETWEB_INCLUDE_DIR civetweb.h REQUIRED)
find_library(CIVETWEB_LIBRARY civetweb REQUIRED)
add_library(civetweb::civetweb UNKNOWN IMPORTED)
set_target_properties(civetweb::civetweb PROPERTIES IMPORTED_LOCATION ${CIVETWEB_LIBRARY}
                                                    INTERFACE_INCLUDE_DIRECTORIES ${CIVETWEB_INCLUDE_DIR})
# The daemons' container image builds with both off: it needs neither
# GoogleTest nor OpenImageIO (deploy/Dockerfile).
option(TREERAY_TESTS "Build the tests and benchmarks" ON)
option(TREERAY_IMAGE_IO "Build libtreeray_image_io (OpenImageIO: EXR, JPEG, image reading)" ON)
if(TREERAY_TESTS)
  find_package(GTest REQUIRED)
endif()
# libFuzzer targets (tests/fuzz/): everything is built with the fuzzer's
# coverage, AddressSanitizer and UndefinedBehaviorSanitizer (UB aborts, so
# the fuzzer keeps the input). Needs clang (clang-14, libclang-rt-14-dev).
option(TREERAY_FUZZ "Build the libFuzzer targets bin/fuzz_* (clang only)" OFF)
if(TREERAY_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "TREERAY_FUZZ needs clang: -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_C_COMPILER=clang-14")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()
# Sanitizer builds of the tests (CI: "address,undefined", and "thread"):
# every target is built with them; UB aborts so that a test fails.
set(TREERAY_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined or thread")
# Line tables (-g1) are all a report needs: its stacks, inlined frames
# included, and the suppressions' function names. Full debug info made
# these builds take a third longer (one test file: 38 s at -g, 29 s at
# -g1), and they are most of CI's sanitizer step.
if(TREERAY_SANITIZE)
  add_compile_options(-fsanitize=${TREERAY_SANITIZE} -fno-omit-frame-pointer -g1)
  if(TREERAY_SANITIZE MATCHES "undefined")
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
  if(TREERAY_SANITIZE MATCHES "thread")
    # A fence in a header (Abseil's flags) that TSan does not model; none of ours.
    add_compile_options(-Wno-tsan)
  endif()
  add_link_options(-fsanitize=${TREERAY_SANITIZE})
endif()
# ThreadSanitizer sees only what is built with it, and Debian's Abseil is
# not: every absl::Mutex (ours and gRPC's) would look like no lock at all.
# Given Debian's Abseil source (TREERAY_ABSL_SOURCE, from `apt-get source
# abseil`: .ci/sanitizers.sh), its synchronization code is built here with
# TSan against the installed headers and linked whole into every binary,
# whose exported definitions then take the place of the shared library's
# for gRPC too.
set(TREERAY_ABSL_SOURCE "" CACHE PATH "Debian's Abseil source tree, for TSan builds")
if(TREERAY_SANITIZE MATCHES "thread" AND TREERAY_ABSL_SOURCE)
  set(sync ${TREERAY_ABSL_SOURCE}/absl/synchronization)
  add_library(treeray_tsan_absl_sync STATIC ${sync}/barrier.cc ${sync}/blocking_counter.cc
    ${sync}/internal/create_thread_identity.cc ${sync}/internal/per_thread_sem.cc ${sync}/internal/waiter.cc
    ${sync}/internal/graphcycles.cc ${sync}/notification.cc ${sync}/mutex.cc
    tests/tsan/spinlock_for_mixed_callers.cc)
  # The wrapper includes spinlock.cc by its full path: that tree's headers
  # must not stand in for Debian's installed (patched) ones.
  set_source_files_properties(tests/tsan/spinlock_for_mixed_callers.cc PROPERTIES
    COMPILE_DEFINITIONS "TREERAY_ABSL_SPINLOCK_CC=\"${TREERAY_ABSL_SOURCE}/absl/base/internal/spinlock.cc\"")
  # What that code calls in the rest of Abseil comes after it on a link line.
  target_link_libraries(treeray_tsan_absl_sync PUBLIC absl::base absl::spinlock_wait absl::raw_logging_internal
    absl::malloc_internal absl::stacktrace absl::symbolize absl::time absl::int128)
  add_link_options(-rdynamic)
endif()
if(TREERAY_IMAGE_IO)
  # OpenImageIO's CMake config names OpenCV's include dir; pkg-config does not.
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
endif()
find_package(PNG REQUIRED)
# A binary records only the shared libraries it uses (the daemons link the
# common library but never its PNG writer).
add_link_options(LINKER:--as-needed)

enable_testing()
add_subdirectory(proto)
add_subdirectory(common)
if(TARGET treeray_tsan_absl_sync)
  # Once per executable, through the library every binary links.
  target_link_libraries(treeray_common PUBLIC "$<LINK_LIBRARY:WHOLE_ARCHIVE,treeray_tsan_absl_sync>")
endif()
add_subdirectory(cluster)
add_subdirectory(node)
add_subdirectory(coordinator)
add_subdirectory(cli)
if(TREERAY_TESTS)
  add_subdirectory(tests)
endif()
if(TREERAY_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
