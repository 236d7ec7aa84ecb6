// The coordinator's HTTP side (`treeray-coordinator --http H:P`, off by
// default): a read-only web page that draws the tree (slots as boxes with
// path code, address, elements, fill and health), the links of the last
// frame with their rays/s and bytes/s, and the current frame refining pass
// by pass; the JSON and image it reads; and /metrics in Prometheus' text
// format. Plain HTML, SVG and JS served from the binary: no build step, no
// internet. Nothing here changes the cluster, so nothing asks for the token.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "common/http_server.h"
#include "common/image.h"
#include "coordinator/coordinator.h"

namespace treeray {

// Routes: "/" (the page), "/api/tree" (JSON), "/frame.bmp", "/metrics".
// The frame shown is the coordinator's latest image, kept only with
// CoordinatorOptions::keep_latest_image.
absl::StatusOr<std::unique_ptr<HttpServer>> StartWebView(const std::string& address,
                                                         Coordinator* coordinator,
                                                         std::string token = "");

// The parts, for tests.
std::string TreeJson(const wire::ClusterStatus& status, const Activity& activity);
std::string CoordinatorMetrics(const wire::ClusterStatus& status, const Activity& activity);
// 24-bit BMP of the image in 8-bit sRGB (what every browser shows, and
// written without an image library).
std::string EncodeBmp(const Image& image);

}  // namespace treeray
