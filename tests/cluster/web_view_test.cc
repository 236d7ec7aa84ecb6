// What a cluster shows over HTTP: /metrics on the coordinator and on every
// node daemon, scraped and parsed as Prometheus' text format and checked
// against the frame that ran; and the coordinator's web view, loaded in
// headless Chromium, with an element per slot in its DOM and a screenshot
// kept (skipped, saying so, where Chromium is not installed).
#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/http_server.h"
#include "tests/testing/local_cluster.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::LocalCluster;
using ::treeray::testing::RunCli;
using ::treeray::testing::RunResult;
using ::treeray::testing::RunShell;
using ::treeray::testing::ScenePath;
using ::treeray::testing::ScratchDir;

constexpr int kNodes = 7;

// A metric or label name: [a-zA-Z_:][a-zA-Z0-9_:]* (labels without ':').
size_t NameEnd(const std::string& s, size_t at, bool colon) {
  auto ok = [&](char c, bool first) {
    return std::isalpha(static_cast<unsigned char>(c)) || c == '_' || (colon && c == ':') ||
           (!first && std::isdigit(static_cast<unsigned char>(c)));
  };
  if (at >= s.size() || !ok(s[at], true)) return std::string::npos;
  while (at < s.size() && ok(s[at], false)) ++at;
  return at;
}

// One sample line of the text format: NAME[{LABEL="VALUE",...}] NUMBER.
// Its name and number, or false when the line is not one.
bool ParseSample(const std::string& line, std::string* name, std::string* number) {
  size_t at = NameEnd(line, 0, true);
  if (at == std::string::npos) return false;
  *name = line.substr(0, at);
  if (at < line.size() && line[at] == '{') {
    ++at;
    while (at < line.size() && line[at] != '}') {
      at = NameEnd(line, at, false);
      if (at == std::string::npos || line.compare(at, 2, "=\"") != 0) return false;
      at += 2;
      while (at < line.size() && line[at] != '"') at += line[at] == '\\' ? 2 : 1;
      if (at >= line.size()) return false;
      ++at;  // the closing quote
      if (at < line.size() && line[at] == ',') ++at;
    }
    if (at >= line.size()) return false;
    ++at;  // '}'
  }
  if (at >= line.size() || line[at] != ' ') return false;
  *number = line.substr(at + 1);
  return !number->empty() && number->find(' ') == std::string::npos;
}

// A scrape, parsed: sample (name{labels}) -> value. Fails the test on any
// line the text format does not allow: a sample before its family's TYPE,
// a family whose samples are apart, a value that is not a number.
std::map<std::string, double> ParseMetrics(const std::string& text) {
  static const std::set<std::string> kTypes = {"counter", "gauge", "histogram", "summary",
                                               "untyped"};
  std::map<std::string, double> out;
  std::set<std::string> typed;
  std::string current;
  for (const absl::string_view line_view : absl::StrSplit(text, '\n', absl::SkipEmpty())) {
    const std::string line(line_view);
    if (absl::StartsWith(line, "# HELP ")) continue;
    if (absl::StartsWith(line, "# TYPE ")) {
      const std::vector<std::string> f = absl::StrSplit(line.substr(7), ' ');
      EXPECT_TRUE(f.size() == 2 && NameEnd(f[0], 0, true) == f[0].size() && kTypes.count(f[1]))
          << line;
      if (f.empty()) continue;
      EXPECT_FALSE(typed.count(f[0])) << "TYPE twice: " << line;
      typed.insert(f[0]);
      current = f[0];
      continue;
    }
    std::string name, v;
    if (!ParseSample(line, &name, &v)) {
      ADD_FAILURE() << "not a sample line: '" << line << "'";
      continue;
    }
    EXPECT_TRUE(typed.count(name)) << "sample before its TYPE: " << line;
    EXPECT_EQ(name, current) << "samples of " << name << " apart: " << line;
    char* end = nullptr;
    const double value = std::strtod(v.c_str(), &end);
    EXPECT_TRUE(end != nullptr && *end == '\0') << "not a number: " << line;
    const std::string key = line.substr(0, line.rfind(' '));
    EXPECT_FALSE(out.count(key)) << "sample twice: " << line;
    out[key] = value;
  }
  return out;
}

double Sum(const std::map<std::string, double>& m, const std::string& prefix) {
  double s = 0;
  for (const auto& [k, v] : m)
    if (absl::StartsWith(k, prefix)) s += v;
  return s;
}

// The sample `key`; a failure naming it when the scrape lacks it.
double At(const std::map<std::string, double>& m, const std::string& key) {
  auto it = m.find(key);
  if (it == m.end()) {
    ADD_FAILURE() << "no sample " << key;
    return NAN;
  }
  return it->second;
}

std::string AddressAfter(const std::string& log, const std::string& marker) {
  const size_t at = log.find(marker);
  if (at == std::string::npos) return "";
  const size_t from = at + marker.size();
  return log.substr(from, log.find_first_of("/ \n", from) - from);
}

class WebView : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    cluster_ = new LocalCluster();
    // The coordinator and node 1 log JSON lines (--log-format json). The
    // scene's copies are ancestors' sets only, so that rays travel between
    // the slots and the links show.
    cluster_->SetCoordinatorArgs(
        {"--http", "127.0.0.1:0", "--log-format", "json", "--whole_copies=false"});
    for (int k = 1; k <= kNodes; ++k) cluster_->SetNodeArgs(k, {"--metrics", "127.0.0.1:0"});
    cluster_->SetNodeArgs(1, {"--metrics", "127.0.0.1:0", "--log-format", "json"});
    const absl::Status st = cluster_->Start(kNodes, 1);
    ASSERT_TRUE(st.ok()) << st;
    http_ = new std::string(AddressAfter(cluster_->Log(0), "web view at http://"));
    ASSERT_FALSE(http_->empty()) << cluster_->Log(0);
    // One progressive frame: 64 x 48 at 4 spp in 2 passes.
    const RunResult r = RunCli(absl::StrCat(
        "render ", ScenePath("cornell.json"), " -o ", dir_->path(), "/a.png",
        " --width 64 --height 48 --spp 4 --passes 2 --coordinator ", cluster_->coordinator()));
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  static void TearDownTestSuite() {
    EXPECT_TRUE(cluster_->Stop()) << cluster_->Log(0);
    delete cluster_;
    delete http_;
  }
  static LocalCluster* cluster_;
  static std::string* http_;
  static inline ScratchDir* dir_ = new ScratchDir();
};
LocalCluster* WebView::cluster_ = nullptr;
std::string* WebView::http_ = nullptr;

TEST_F(WebView, MetricsParseAndAgreeWithTheFrame) {
  auto coord = HttpGet(*http_, "/metrics");
  ASSERT_TRUE(coord.ok()) << coord.status();
  EXPECT_EQ(coord->status, 200);
  EXPECT_NE(coord->content_type.find("text/plain; version=0.0.4"), std::string::npos)
      << coord->content_type;
  const auto c = ParseMetrics(coord->body);
  EXPECT_EQ(At(c, "treeray_cluster_slots"), kNodes);
  EXPECT_EQ(At(c, "treeray_cluster_slots_registered"), kNodes);
  EXPECT_EQ(At(c, "treeray_frames_total"), 1);
  EXPECT_EQ(At(c, "treeray_placements_total"), 1);
  EXPECT_GT(At(c, "treeray_frame_seconds_total"), 0);
  EXPECT_EQ(Sum(c, "treeray_slot_up{"), kNodes);
  EXPECT_EQ(Sum(c, "treeray_slot_elements{"), At(c, "treeray_scene_elements"));
  EXPECT_EQ(At(c, "treeray_last_frame_rays{type=\"primary\"}"), 64 * 48 * 4);
  // Every node: its own scrape, and together the frame's rays.
  double primary = 0, shadow = 0, sent = 0;
  for (int k = 1; k <= kNodes; ++k) {
    const std::string at = AddressAfter(cluster_->Log(k), "metrics at http://");
    ASSERT_FALSE(at.empty()) << cluster_->Log(k);
    auto node = HttpGet(at, "/metrics");
    ASSERT_TRUE(node.ok()) << node.status();
    const auto n = ParseMetrics(node->body);
    EXPECT_EQ(At(n, "treeray_node_slot"), k);
    EXPECT_EQ(At(n, "treeray_node_frames_total"), 2) << "slot " << k << ": one node frame per pass";
    EXPECT_EQ(At(n, absl::StrCat("treeray_node_elements{slot=\"", k, "\"}")),
              Sum(c, absl::StrCat("treeray_slot_elements{slot=\"", k, "\",")))
        << "slot " << k;
    EXPECT_GT(At(n, "treeray_process_resident_bytes"), 0);
    primary += At(n, "treeray_node_rays_traced_total{type=\"primary\"}");
    shadow += At(n, "treeray_node_rays_traced_total{type=\"shadow\"}");
    sent += Sum(n, "treeray_link_ray_packets_total{");
  }
  EXPECT_EQ(primary, 64 * 48 * 4);
  EXPECT_EQ(shadow, At(c, "treeray_last_frame_rays{type=\"shadow\"}"));
  EXPECT_GT(sent, 0);
  auto missing = HttpGet(*http_, "/nothing");
  ASSERT_TRUE(missing.ok());
  EXPECT_EQ(missing->status, 404);
}

TEST_F(WebView, TreeJsonNamesEverySlotAndTheLastFramesLinks) {
  auto r = HttpGet(*http_, "/api/tree");
  ASSERT_TRUE(r.ok()) << r.status();
  const nlohmann::json j = nlohmann::json::parse(r->body);
  ASSERT_EQ(j["slots"].size(), static_cast<size_t>(kNodes));
  for (int k = 1; k <= kNodes; ++k) {
    EXPECT_EQ(j["slots"][k - 1]["slot"], k);
    EXPECT_EQ(j["slots"][k - 1]["address"], cluster_->node_address(k));
    EXPECT_EQ(j["slots"][k - 1]["health"], "ok");
  }
  EXPECT_FALSE(j["links"].empty());
  EXPECT_EQ(j["passes"], 2);
  EXPECT_EQ(j["pass"], 2);
  auto bmp = HttpGet(*http_, "/frame.bmp");
  ASSERT_TRUE(bmp.ok());
  EXPECT_EQ(bmp->status, 200);
  EXPECT_EQ(bmp->body.substr(0, 2), "BM");
  EXPECT_EQ(bmp->body.size(), 54u + (3 * 64 + 3) / 4 * 4 * 48);
}

TEST_F(WebView, JsonLogsAreOneObjectPerLine) {
  for (int d : {0, 1}) {
    const std::string log = cluster_->Log(d);
    int lines = 0;
    for (const absl::string_view line : absl::StrSplit(log, '\n', absl::SkipEmpty())) {
      const nlohmann::json j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
      ASSERT_TRUE(j.is_object()) << "not a JSON line: " << line;
      for (const char* key : {"time", "program", "level", "message"})
        EXPECT_TRUE(j.contains(key)) << line;
      EXPECT_EQ(j["program"], d == 0 ? "treeray-coordinator" : "treeray-node") << line;
      ++lines;
    }
    EXPECT_GE(lines, 2) << log;
  }
  EXPECT_NE(cluster_->Log(2).find("treeray-node: slot 2 of 7 ready at"), std::string::npos)
      << "text stays the default";
}

TEST_F(WebView, PageDrawsEverySlotInChromium) {
  const RunResult which = RunShell("command -v chromium || command -v chromium-browser");
  if (which.exit_code != 0) {
    // In CI a skip would pass a check that never ran.
    const char* ci = std::getenv("CI");
    if (ci != nullptr && std::string(ci) == "true")
      FAIL() << "CI=true and chromium is not installed: page not tested";
    GTEST_SKIP() << "chromium is not installed (Debian: apt-get install chromium); page not tested";
  }
  const std::string browser = std::string(absl::StripAsciiWhitespace(which.output));
  const std::string flags =
      "--headless --no-sandbox --disable-gpu --disable-dev-shm-usage --no-first-run "
      "--user-data-dir=" +
      dir_->path() + "/profile --virtual-time-budget=4000";
  const RunResult dom = RunShell(absl::StrCat("timeout 60 ", browser, " ", flags,
                                              " --dump-dom http://", *http_, "/ 2>/dev/null"));
  ASSERT_EQ(dom.exit_code, 0) << dom.output.substr(0, 2000);
  for (int k = 1; k <= kNodes; ++k) {
    EXPECT_NE(dom.output.find(absl::StrCat("id=\"slot-", k, "\"")), std::string::npos)
        << "slot " << k << " not drawn";
    EXPECT_NE(dom.output.find(cluster_->node_address(k)), std::string::npos)
        << "slot " << k << "'s address";
  }
  EXPECT_NE(dom.output.find("7 of 7 slots registered"), std::string::npos);
  EXPECT_NE(dom.output.find("class=\"link\""), std::string::npos) << "no link rows";
  EXPECT_NE(dom.output.find("/frame.bmp?v="), std::string::npos) << "no frame image";
  // The screenshot is kept beside the binaries (tests/bench/run_web_view.sh
  // copies one to tests/bench/results/).
  const std::string shot = std::string(TREERAY_BIN_DIR) + "/web_view.png";
  const RunResult png = RunShell(absl::StrCat("timeout 60 ", browser, " ", flags,
                                              " --window-size=1280,900 --screenshot=", shot,
                                              " http://", *http_, "/ 2>&1"));
  ASSERT_EQ(png.exit_code, 0) << png.output.substr(0, 2000);
  auto img = ReadImage(shot);
  ASSERT_TRUE(img.ok()) << img.status();
  EXPECT_EQ(img->width, 1280);
}

}  // namespace
}  // namespace treeray
