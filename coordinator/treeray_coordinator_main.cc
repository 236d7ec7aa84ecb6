// treeray-coordinator: the cluster's coordinator, as a daemon.
//   treeray-coordinator --listen HOST:PORT --nodes N
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "cluster/daemon.h"
#include "cluster/transport_flags.h"
#include "common/byte_count.h"
#include "common/flag_names.h"
#include "common/log_line.h"
#include "coordinator/coordinator_service.h"
#include "coordinator/web_view.h"
#include "coordinator/work_balance.h"

ABSL_FLAG(std::string, listen, "0.0.0.0:7100",
          "HOST:PORT to serve the coordinator service on (port 0 = any free one)");
ABSL_FLAG(int, nodes, 0, "slots of the tree: node daemons to wait for (required)");
ABSL_FLAG(std::string, log_format, "text",
          "stderr lines: text (\"program: message\") or json (one object per line)");
ABSL_FLAG(uint64_t, capacity, 0, "elements a slot holds before it balances (0 = ceil(E/N))");
ABSL_FLAG(bool, spread_primaries, true,
          "every slot issues camera rays, pixel runs dealt in turn, instead of the camera's slot "
          "alone (false: only to measure what it saves)");
ABSL_FLAG(bool, copies, true,
          "send small upper slots' elements down the tree as read-only copies, so rays test "
          "them where they are (false: only to measure what they save)");
ABSL_FLAG(bool, whole_copies, true,
          "with --copies: a scene whose elements take at most 10 MiB goes whole to every slot, "
          "so rays meet no other slot (false: ancestors' sets only)");
ABSL_FLAG(double, balance_min_gain, treeray::WorkBalance::kMinGain,
          "a frame that asks for work balance (RenderRequest.balance_work) places the scene again "
          "when the weights say the modelled speedup gains this factor (0: whenever one asks)");
ABSL_FLAG(std::string, max_upload, "8G",
          "BYTES a scene upload may hold, files together (suffix K, M, G or T for powers of 1024)");
ABSL_FLAG(int, max_renders, 4,
          "renders running or waiting at once; more are refused (RESOURCE_EXHAUSTED)");
ABSL_FLAG(std::string, http, "",
          "HOST:PORT for the read-only web view of the tree and /metrics over HTTP (port 0 = any "
          "free one; "
          "PORT or :PORT = 127.0.0.1 only); with --token-file every request must give the token "
          "(Authorization: Bearer, or Basic with the token as password); off when empty");
ABSL_FLAG(
    absl::Duration, wait_for_node, absl::Seconds(30),
    "how long a frame that lost a node waits for a spare or for the node to return before it fails "
    "naming the slot (a render's own --wait-for-node overrides it)");

namespace treeray {
namespace {

// --nodes, --capacity, --wait-for-node; the rest is the daemon's own.
absl::StatusOr<CoordinatorOptions> OptionsFromFlags() {
  const int nodes = absl::GetFlag(FLAGS_nodes);
  if (nodes < 1 || nodes > 1 << 20)
    return absl::InvalidArgumentError("--nodes: must be 1..1048576");
  CoordinatorOptions options;
  options.nodes = static_cast<Slot>(nodes);
  options.capacity = absl::GetFlag(FLAGS_capacity);
  options.copies = absl::GetFlag(FLAGS_copies);
  options.whole_copy_bytes = absl::GetFlag(FLAGS_whole_copies) ? kWholeSceneCopyBytes : 0;
  options.spread_primaries = absl::GetFlag(FLAGS_spread_primaries);
  options.balance_min_gain = absl::GetFlag(FLAGS_balance_min_gain);
  if (!(options.balance_min_gain >= 0 && options.balance_min_gain <= 100))
    return absl::InvalidArgumentError("--balance_min_gain: must be 0..100");
  options.poll_interval = absl::Milliseconds(5);
  options.wait_for_node = absl::GetFlag(FLAGS_wait_for_node);
  if (options.wait_for_node < absl::ZeroDuration() || options.wait_for_node > absl::Hours(24))
    return absl::InvalidArgumentError("--wait-for-node: must be 0..24h");
  options.heartbeat_timeout = absl::Seconds(15);  // three of the nodes' 5 s heartbeats
  options.log = true;
  options.keep_latest_image = !absl::GetFlag(FLAGS_http).empty();
  return options;
}

// --max-upload and --max-renders, with the cluster's token.
absl::StatusOr<ServiceOptions> ServiceOptionsFromFlags(const std::string& token, bool tls) {
  ServiceOptions service_options;
  service_options.token = token;
  service_options.tls = tls;
  auto max_upload = ParseByteCount(absl::GetFlag(FLAGS_max_upload));
  if (!max_upload.ok())
    return absl::InvalidArgumentError(
        absl::StrCat("--max-upload: ", max_upload.status().message()));
  service_options.max_upload_bytes = *max_upload;
  if (absl::GetFlag(FLAGS_max_renders) < 1)
    return absl::InvalidArgumentError("--max-renders: must be >= 1");
  service_options.max_renders = absl::GetFlag(FLAGS_max_renders);
  return service_options;
}

int Main() {
  auto fail = [](const absl::Status& st, int code) {
    LogF("treeray-coordinator", "error: %s\n", std::string(st.message()).c_str());
    return code;
  };
  if (absl::Status st = SetLogFormat(absl::GetFlag(FLAGS_log_format)); !st.ok()) {
    std::fprintf(stderr, "%s: error: %s\n", "treeray-coordinator",
                 std::string(st.message()).c_str());
    return 2;
  }
  auto options = OptionsFromFlags();
  if (!options.ok()) return fail(options.status(), 2);
  auto transport = TransportFromFlags(/*daemon=*/true);
  if (!transport.ok()) return fail(transport.status(), 2);
  auto token = TokenFromFlags();
  if (!token.ok()) return fail(token.status(), 2);
  auto service_options = ServiceOptionsFromFlags(*token, transport->secure());
  if (!service_options.ok()) return fail(service_options.status(), 2);
  options->channels = transport->Channels(*token);  // nodes ask for the token too
  Coordinator coordinator(*options);
  CoordinatorServiceImpl service(&coordinator, *service_options);
  const std::string listen = absl::GetFlag(FLAGS_listen);
  // Nodes show a certificate (mTLS); a CLI need not, and gives the token.
  auto server =
      StartServer(listen, &service, transport->ServerCredentials(ClientCerts::kVerifyIfGiven));
  if (!server.ok()) return fail(server.status(), 1);
  std::unique_ptr<HttpServer> http;
  if (const std::string at = absl::GetFlag(FLAGS_http); !at.empty()) {
    auto started = StartWebView(at, &coordinator, *token);  // with a token, the page asks for it
    if (!started.ok())
      return fail(absl::Status(started.status().code(),
                               absl::StrCat("--http: ", started.status().message())),
                  1);
    http = *std::move(started);
    LogF("treeray-coordinator", "web view at http://%s/ (metrics at /metrics)\n",
         http->address().c_str());
  }
  LogF("treeray-coordinator", "ready on %s, waiting for %d nodes\n",
       WithPort(listen, server->port).c_str(), static_cast<int>(options->nodes));
  const int sig = WaitForTermination();
  LogF("treeray-coordinator", "signal %d, stopping\n", sig);
  http.reset();
  server->server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  return 0;
}

}  // namespace
}  // namespace treeray

int main(int argc, char** argv) {
  treeray::BlockTerminationSignals();
  absl::SetProgramUsageMessage(
      "treeray-coordinator --listen HOST:PORT --nodes N [--capacity K] [--tls-cert F --tls-key F "
      "--tls-ca F] "
      "[--token-file F] [--max-upload BYTES] [--max-renders N] [--wait-for-node 30s]");
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  std::vector<std::string> flag_names;
  treeray::AcceptDashedFlagNames(argc, argv, flag_names);
  absl::ParseCommandLine(argc, argv);
  return treeray::Main();
}
