// What the CLI says of a finished frame: one line on stdout, the --stats
// JSON, and the lines and images written after each pass or tile.
#pragma once

#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>

#include "coordinator/frame_request.h"

namespace treeray {

// The frame's figures as the --stats file holds them.
nlohmann::json StatsJson(const FrameResult& r, uint64_t degenerate_dropped, RecursionMode mode,
                         double load_s, double wall_s);
// The run's line, and --stats when given; the exit code.
int Report(const std::string& out, const FrameResult& result, uint64_t degenerate,
           RecursionMode mode, double load_s, double wall_s);
// `--passes`: after each pass the image so far goes to `out`, and the
// previous pass's estimated error (RMSE against this one) is printed.
std::function<void(const PassImage&)> PassWriter(const std::string& out);
// `--tiles`: after each tile the image so far goes to `out` (a pass's
// last tile is written by the pass's writer when there are passes).
std::function<void(const PassImage&)> TileWriter(const std::string& out);

}  // namespace treeray
